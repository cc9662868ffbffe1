"""The controller interface shared by PID+FSA, MPC1, MPC2 and users' own controllers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..config import SystemConfig
from ..levels import ForceLevels
from ..plants import PlantState

__all__ = ["Controller", "ControlSetup", "Reference"]


@runtime_checkable
class Reference(Protocol):
    """A position reference: :class:`~ddc_core.trajectory.Trajectory` or a looping one."""

    def sample(self, t_s: Any) -> tuple[np.ndarray, np.ndarray]:
        """Reference position (m) and velocity (m/s) at the times ``t_s`` (s)."""
        ...


@dataclass(frozen=True)
class ControlSetup:
    """What a controller may know about the loop it joins: the system, its force levels
    and the state at the moment it takes over (read-only; not the plant itself)."""

    system: SystemConfig
    levels: ForceLevels
    state: PlantState


@runtime_checkable
class Controller(Protocol):
    """Anything with a sample time and these methods drives the closed loop.

    :class:`~ddc_core.engine.ClosedLoop` (and so ``simulate()`` and the live dashboard)
    calls ``reset`` once when the controller takes over, then ``step`` once every
    ``sample_time_s`` with the present time, the plant state and the reference; ``step``
    answers the 1-based force level to apply until the next call. ``update`` changes the
    live-tunable fields (the config's ``live_fields``) without a restart.
    """

    sample_time_s: float

    def reset(self, setup: ControlSetup) -> None:
        """Prepare for a run from ``setup`` (system, levels, present state)."""
        ...

    def step(self, t_s: float, state: PlantState, reference: Reference) -> int:
        """Return the level to apply from ``t_s`` on."""
        ...

    def update(self, **fields: Any) -> None:
        """Change live-tunable fields; they apply from the next step on."""
        ...

    def stats(self) -> dict:
        """Counters worth reporting after a run (solver nodes, infeasible steps...)."""
        ...
