"""Fair dispatch between API keys: the next free worker goes to the key that has least.

Among the keys with queued runs, the next run is the oldest run of the key with the
fewest runs running; ties go to the key served longest ago, then to the oldest run. So
a key that floods the queue gets at most its share of the workers while another key
waits, and a lone key still gets every worker.
"""

from __future__ import annotations

import itertools

__all__ = ["FairQueue"]


class FairQueue:
    """Remembers when each key was last served; :meth:`pick` chooses the next run."""

    def __init__(self) -> None:
        self._served: dict[str, int] = {}
        self._clock = itertools.count(1)

    def pick(self, heads: dict[str, int], running: dict[str, int]) -> tuple[str, int]:
        """The (owner, seq) to dispatch next.

        Parameters
        ----------
        heads : dict
            Owner -> ``seq`` of its oldest queued run (at least one owner).
        running : dict
            Owner -> its runs running now (missing: none).
        """
        owner = min(heads, key=lambda o: (running.get(o, 0), self._served.get(o, 0), heads[o]))
        self._served[owner] = next(self._clock)
        return owner, heads[owner]
