"""A valve stuck closed or open: the levels it leaves, and a controller that knows.

A level is a line per chamber (:class:`~ddc_core.levels.ForceLevels` ``lines``). With
valve (chamber i, line j) stuck closed, the levels with chamber i on line j are
impossible: a command for one keeps chamber i on its present line (or, when the fault
finds it on line j, moves it to the next lower line, else the next higher). Stuck open,
every level with chamber i off line j is impossible: chamber i stays on line j whatever
is commanded (its other valves are kept closed, so no two lines short-circuit).
:class:`FaultAware` gives a controller only the possible levels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .config_mismatch import ValveFault
from .controllers.base import Controller, ControlSetup, Reference
from .levels import ForceLevels
from .plants import PlantState

__all__ = ["impossible_levels", "StuckValve", "FaultAware"]


def impossible_levels(levels: ForceLevels, fault: ValveFault) -> np.ndarray:
    """The 1-based levels that ``fault`` makes impossible, ascending."""
    on_line = levels.lines[:, fault.chamber - 1] == fault.line - 1
    bad = on_line if fault.mode == "closed" else ~on_line
    return np.flatnonzero(bad) + 1


class StuckValve:
    """What the valves do with a commanded level once ``fault`` has struck."""

    def __init__(self, levels: ForceLevels, fault: ValveFault):
        self.fault = fault
        self.chamber, self.line = fault.chamber - 1, fault.line - 1
        self.n_lines = len(levels.system.line_pressures_pa)
        self._level_of = {tuple(row): k + 1 for k, row in enumerate(levels.lines.tolist())}
        self._lines = levels.lines
        self.impossible = impossible_levels(levels, fault)

    def actuate(self, commanded: int, present: int) -> int:
        """The 1-based level applied when ``commanded`` is asked at level ``present``."""
        lines = list(self._lines[commanded - 1])
        if self.fault.mode == "open":
            lines[self.chamber] = self.line
        elif lines[self.chamber] == self.line:
            keep = int(self._lines[present - 1][self.chamber])
            if keep == self.line:
                keep = self.line - 1 if self.line > 0 else self.line + 1
            lines[self.chamber] = keep
        return self._level_of[tuple(lines)]


class FaultAware:
    """``inner`` run on the levels ``valve`` leaves possible (its answers mapped back).

    Parameters
    ----------
    inner : Controller
        Any controller; it is reset with the reduced level table.
    valve : StuckValve
        The fault, on the controller's (nominal) levels.
    """

    def __init__(self, inner: Controller, valve: StuckValve):
        self.inner = inner
        self.valve = valve
        self.sample_time_s = inner.sample_time_s

    def reset(self, setup: ControlSetup) -> None:
        """Reset ``inner`` with only the possible levels of ``setup``."""
        levels = setup.levels
        keep = np.setdiff1d(np.arange(1, levels.count + 1), self.valve.impossible)
        self.allowed = keep
        self._reduced_of = {int(level): i + 1 for i, level in enumerate(keep)}
        reduced = ForceLevels(
            levels.system,
            levels.lines[keep - 1],
            levels.pressures_pa[keep - 1],
            levels.forces_n[keep - 1],
        )
        self.inner.reset(ControlSetup(setup.system, reduced, self._reduced(setup.state)))

    def step(self, t_s: float, state: PlantState, reference: Reference) -> int:
        """The inner controller's level, as a level of the full table."""
        return int(self.allowed[self.inner.step(t_s, self._reduced(state), reference) - 1])

    def update(self, **fields: Any) -> None:
        """Passed on to ``inner``."""
        self.inner.update(**fields)

    def stats(self) -> dict:
        """``inner``'s counters and the levels dropped."""
        return {**self.inner.stats(), "levels_dropped": int(self.valve.impossible.size)}

    def _reduced(self, state: PlantState) -> PlantState:
        level = state.level
        if level not in self._reduced_of:  # the fault found it on a level now impossible
            level = self.valve.actuate(level, level)
        return PlantState(state.x_m, state.v_m_s, state.pressures_pa, self._reduced_of[level])


class Actuator:
    """Between the controllers' level numbers and the plant's, through a stuck valve.

    A level number means the same valve combination to both; the numbers differ where
    the truth's line pressures order the forces otherwise. From the fault's ``from_s``
    on (at the first controller sample at or after it) the stuck valve acts.
    """

    def __init__(self, model: ForceLevels, plant: ForceLevels, fault: ValveFault | None):
        plant_of = {tuple(row): k + 1 for k, row in enumerate(plant.lines.tolist())}
        self._plant = np.array([0] + [plant_of[tuple(row)] for row in model.lines.tolist()])
        self._model = np.argsort(self._plant[1:]) + 1
        self._model = np.concatenate([[0], self._model])
        self.fault = fault
        self.valve = StuckValve(plant, fault) if fault is not None else None
        self.known_valve = StuckValve(model, fault) if fault is not None else None

    def to_model(self, plant_level: int) -> int:
        """The controllers' number of the plant's level."""
        return int(self._model[plant_level])

    def to_plant(self, level: int, present: int, t_s: float) -> int:
        """The plant level that the controllers' ``level`` gives at ``t_s``."""
        commanded = int(self._plant[level])
        if self.valve is None or t_s < self.valve.fault.from_s - 1e-9:
            return commanded
        return self.valve.actuate(commanded, present)

    def learns(self, t_s: float) -> bool:
        """True when a known fault has struck by ``t_s``."""
        return (
            self.known_valve is not None
            and self.known_valve.fault.known
            and (t_s >= self.known_valve.fault.from_s - 1e-9)
        )
