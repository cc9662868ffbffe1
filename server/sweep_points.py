"""Sweep points checked against a base validated once: O(base + points), not O(base x points).

A point's overrides rarely touch the trajectory, and the trajectory (up to 200,000 samples)
is the only large part of a config. :class:`PointChecker` validates each point on a light
copy of the base whose trajectory is a one-segment stand-in of the same length, then puts
the base's own (already validated) trajectory back. That is exact: the only rule that reads
the trajectory besides its own is the stroke check against ``system.stroke_limit_m``, so
a point that overrides the trajectory, the stroke limit or the whole system is validated
with the full base instead.
"""

from __future__ import annotations

from typing import Any

from ddc_core import SimulationConfig
from ddc_core.sweeps import apply_overrides

__all__ = ["PointChecker", "reads_trajectory"]

_TRAJECTORY_READERS = ("system", "system.stroke_limit_m")


def reads_trajectory(overrides: dict[str, Any]) -> bool:
    """True when a rule that reads the trajectory depends on one of ``overrides``."""
    return any(
        path == "trajectory" or path.startswith("trajectory.") or path in _TRAJECTORY_READERS
        for path in overrides
    )


def _length_s(base: SimulationConfig) -> float:
    traj = base.trajectory
    if traj.samples is not None:
        return float(traj.samples[-1][0])
    return float(sum(s.duration_s for s in traj.resolved_segments()))


class PointChecker:
    """Each point's validated config, from ``base`` validated once.

    Parameters
    ----------
    base : SimulationConfig
        The sweep's validated base.
    """

    def __init__(self, base: SimulationConfig):
        self.base = base
        stand_in = {"segments": [{"duration_s": _length_s(base), "target_m": 0.0}]}
        light = base.model_dump(mode="json", exclude={"trajectory"})
        self._light = SimulationConfig.model_validate({**light, "trajectory": stand_in})

    def config(self, overrides: dict[str, Any]) -> SimulationConfig:
        """The point's config; raises what :func:`ddc_core.sweeps.apply_overrides` raises."""
        if reads_trajectory(overrides):
            return apply_overrides(self.base, overrides)
        point = apply_overrides(self._light, overrides)
        return point.model_copy(update={"trajectory": self.base.trajectory})
