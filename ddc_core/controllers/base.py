"""The controller interface shared by PID+FSA, MPC1, MPC2 and users' own controllers."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from ..plants import Plant, PlantState
from ..trajectory import Trajectory

__all__ = ["Controller"]


@runtime_checkable
class Controller(Protocol):
    """Anything with a sample time and one step method drives the simulation.

    ``simulate()``, the live dashboard and a user's own loop call it the same way: once
    every ``sample_time_s`` with the present time, the plant state and the reference;
    it answers the 1-based force level to apply until the next call.
    """

    sample_time_s: float

    def reset(self, plant: Plant) -> None:
        """Prepare for a run on ``plant`` (its levels, system and initial state)."""

    def step(self, t_s: float, state: PlantState, reference: Trajectory) -> int:
        """Return the level to apply from ``t_s`` on."""

    def stats(self) -> dict:
        """Counters worth reporting after a run (solver nodes, infeasible steps...)."""
