"""Metrics since the last change of settings, and the history of a session's tries.

:class:`LiveSimulation` counts its metrics from its last reset. While tuning, what
matters is how the present settings do: :class:`TrialTracker` restarts the figures
whenever the settings in effect change (controller, tuning, plant or trajectory) or the
simulation is reset, says since when, and keeps each finished try (its settings and
e_rms, e_max, P_used, N_shift over its span) so that tries can be compared and
returned to. The error figures come from the session's 20 ms samples; the energy and
shift counts from the simulation's running totals.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ddc_core.config import SimulationConfig

from .controls import ControlValues
from .live import LiveFrame

__all__ = ["Trial", "TrialTracker", "MIN_TRIAL_S", "describe_change"]

# A try shorter than this (s) is not kept in the history (a slider being dragged).
MIN_TRIAL_S = 2.0


@dataclass(frozen=True)
class Trial:
    """One try: its settings and figures over ``start_s``..``end_s`` (simulated time)."""

    number: int
    values: ControlValues
    start_s: float
    end_s: float
    e_rms_mm: float
    e_max_mm: float
    p_used_kw: float
    n_shift: int

    def row(self) -> dict:
        """The try as one flat record (export)."""
        return {
            "try": self.number,
            **asdict(self.values),
            "start_s": self.start_s,
            "end_s": self.end_s,
            "e_rms_mm": self.e_rms_mm,
            "e_max_mm": self.e_max_mm,
            "p_used_kw": self.p_used_kw,
            "n_shift": self.n_shift,
        }


def describe_change(old: SimulationConfig, new: SimulationConfig) -> str:
    """What changed between two configs, in a word or two."""
    if old.controller.kind != new.controller.kind:
        return "controller changed"
    for part in ("trajectory", "plant", "controller"):
        if getattr(old, part) != getattr(new, part):
            return {"controller": "tuning changed"}.get(part, f"{part} changed")
    return "settings changed"


class TrialTracker:
    """Figures since the last change, and the finished tries of one session."""

    def __init__(self) -> None:
        self.trials: list[Trial] = []
        self.since_s = 0.0
        self.reason = "start"
        self._version = -1
        self._config: SimulationConfig | None = None
        self._values = ControlValues()
        self._start_energy_kj = 0.0
        self._start_shifts = 0
        self._last_t = -math.inf
        self._sum_e2 = 0.0
        self._n = 0
        self._e_max = 0.0
        self._now_s = 0.0
        self._energy_kj = 0.0
        self._shifts = 0

    def observe(
        self, frame: LiveFrame, history: dict[str, np.ndarray], values: ControlValues
    ) -> None:
        """Take in a frame and the sample window; restart when the settings changed.

        ``values`` are the controls that produced the settings in effect.
        """
        restarted = frame.t_s < self._now_s - 1e-9
        changed = frame.settings_version != self._version
        if restarted or changed:
            self._finish()
            old = self._config
            self.reason = (
                "reset"
                if restarted
                else "start"
                if old is None
                else describe_change(old, frame.config)
            )
            self._version = frame.settings_version
            self._config = frame.config
            self._values = values
            self.since_s = frame.t_s
            self._start_energy_kj = frame.metrics.e_used_kj
            self._start_shifts = frame.metrics.n_shift
            self._last_t = frame.t_s
            self._sum_e2, self._n, self._e_max = 0.0, 0, 0.0
        t = history["t_s"]
        new = t > self._last_t
        if new.any():
            err = np.abs(history["x_ref_m"][new] - history["x_m"][new])
            self._sum_e2 += float(np.sum(err**2))
            self._n += int(err.size)
            self._e_max = max(self._e_max, float(err.max()))
            self._last_t = float(t[new][-1])
        self._now_s = frame.t_s
        self._energy_kj = frame.metrics.e_used_kj
        self._shifts = frame.metrics.n_shift

    @property
    def duration_s(self) -> float:
        """Simulated time since the last change."""
        return max(self._now_s - self.since_s, 0.0)

    def current(self) -> Trial:
        """The figures of the try under way."""
        span = self.duration_s
        return Trial(
            number=len(self.trials) + 1,
            values=self._values,
            start_s=self.since_s,
            end_s=self._now_s,
            e_rms_mm=1e3 * math.sqrt(self._sum_e2 / self._n) if self._n else 0.0,
            e_max_mm=1e3 * self._e_max,
            p_used_kw=(self._energy_kj - self._start_energy_kj) / span if span > 0 else 0.0,
            n_shift=self._shifts - self._start_shifts,
        )

    def _finish(self) -> None:
        if self._config is not None and self.duration_s >= MIN_TRIAL_S and self._n:
            self.trials.append(self.current())
