"""A background thread that fetches something every period, or sooner when woken."""

from __future__ import annotations

import threading

__all__ = ["Poller"]


class Poller:
    """Calls :meth:`poll` in its own thread every ``period_s`` (sooner after
    :meth:`refresh_soon`, but never within ``min_gap_s`` of the last round) until
    :meth:`stop`. A subclass sets its own state, then calls :meth:`start_polling`."""

    def __init__(self, period_s: float, name: str, min_gap_s: float = 0.0):
        self.period_s = period_s
        self.min_gap_s = min_gap_s
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True, name=name)

    def start_polling(self) -> None:
        """Start the thread."""
        self._thread.start()

    def poll(self) -> None:
        """One round of fetches (the subclass's)."""
        raise NotImplementedError

    def refresh_soon(self) -> None:
        """Fetch now rather than at the end of the period."""
        self._wake.set()

    def stop(self) -> None:
        """End the thread."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=5)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.poll()
            self._wake.wait(self.period_s)
            self._wake.clear()
            if self.min_gap_s:
                self._stop.wait(self.min_gap_s)
