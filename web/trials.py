"""Metrics since the last change of settings, and the history of a session's tries.

:class:`LiveSimulation` counts its metrics from its last reset. While tuning, what
matters is how the present settings do: :class:`TrialTracker` restarts the figures
whenever the settings in effect change (controller, tuning, plant or trajectory), the
simulation is reset, or the looping trajectory starts a new loop, says since when, and
keeps each finished try (its settings and e_rms, e_max, P_used, N_shift over its span)
so that tries can be compared and returned to. A try over one whole loop (38 s of the
paper's trajectory, from a loop start) compares with a batch run; one cut short by a
change, or begun mid-loop, is kept too and flagged partial. The error figures come
from the session's 20 ms samples (split at the loop start); the energy and shift counts
from the simulation's running totals, read at the frame that saw the loop start (within
one chart period, 0.1 s, of it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from ddc_core.config import SimulationConfig
from ddc_core.units import MM_PER_M

from .controls import ControlValues
from .live import LiveFrame

__all__ = ["Trial", "TrialTracker", "MIN_TRIAL_S", "describe_change"]

# A try shorter than this (s) is not kept in the history (a slider being dragged).
MIN_TRIAL_S = 2.0
# Tries kept per session (the oldest go first): about 5 h of whole loops.
MAX_TRIALS = 500
# A try that starts this close to a loop start (s, about one plot period) starts it.
_LOOP_TOLERANCE_S = 0.15


@dataclass(frozen=True)
class Trial:
    """One try: its settings and figures over ``start_s``..``end_s`` (simulated time);
    ``whole``: it covers one whole loop of the trajectory from a loop start."""

    number: int
    values: ControlValues
    start_s: float
    end_s: float
    e_rms_mm: float
    e_max_mm: float
    p_used_kw: float
    n_shift: int
    whole: bool = False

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
            "whole_loop": self.whole,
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
        self._loop: tuple[float, float] | None = None
        self._drop_before = 0

    def drop_before(self, version: int) -> None:
        """Keep nothing of a try run with settings older than ``version`` when settings
        ``version`` (or newer) end it: the settings a page's address asks for replace
        the defaults, and the span before them is nobody's try. Call before requesting
        ``version``; safe from another thread than :meth:`observe`."""
        self._drop_before = version

    def observe(
        self,
        frame: LiveFrame,
        history: dict[str, np.ndarray],
        values: ControlValues,
        loop: tuple[float, float] | None = None,
    ) -> None:
        """Take in a frame and the sample window; restart when the settings changed or
        a loop of the trajectory began.

        ``values`` are the controls that produced the settings in effect; ``loop`` the
        reference's (first loop start, period) in s.
        """
        restarted = frame.t_s < self._now_s - 1e-9
        changed = frame.settings_version != self._version
        if restarted or changed:
            if not (changed and self._version < self._drop_before <= frame.settings_version):
                self._finish()
            old = self._config
            reason = (
                "reset"
                if restarted
                else "start"
                if old is None
                else describe_change(old, frame.config)
            )
            self._version = frame.settings_version
            self._loop = loop
            start = frame.t_s
            if self._starts_loop(start):  # counts from the loop start just passed
                t0, period = loop or (0.0, 1.0)
                start = t0 + period * round((start - t0) / period)
            self._start(frame, start, values, reason)
        t = history["t_s"]
        boundary = self._next_loop_start()
        if boundary is not None and frame.t_s >= boundary:
            self._take(history, t <= boundary + 1e-9)
            self._now_s = boundary
            self._energy_kj = frame.metrics.e_used_kj
            self._shifts = frame.metrics.n_shift
            self._finish(whole=self._starts_loop(self.since_s))
            self._start(frame, boundary, self._values, "new loop")
        self._take(history, np.ones(t.size, dtype=bool))
        self._now_s = frame.t_s
        self._energy_kj = frame.metrics.e_used_kj
        self._shifts = frame.metrics.n_shift

    def _start(self, frame: LiveFrame, t_s: float, values: ControlValues, reason: str) -> None:
        self.reason = reason
        self._config = frame.config
        self._values = values
        self.since_s = t_s
        self._start_energy_kj = frame.metrics.e_used_kj
        self._start_shifts = frame.metrics.n_shift
        self._last_t = max(self._last_t, t_s) if reason == "new loop" else t_s
        self._sum_e2, self._n, self._e_max = 0.0, 0, 0.0

    def _take(self, history: dict[str, np.ndarray], mask: np.ndarray) -> None:
        """Add the samples of ``mask`` not taken yet to the try under way."""
        t = history["t_s"]
        new = mask & (t > self._last_t)
        if new.any():
            err = np.abs(history["x_ref_m"][new] - history["x_m"][new])
            self._sum_e2 += float(np.sum(err**2))
            self._n += int(err.size)
            self._e_max = max(self._e_max, float(err.max()))
            self._last_t = float(t[new][-1])

    def _next_loop_start(self) -> float | None:
        if self._loop is None:
            return None
        t0, period = self._loop
        k = math.floor((self.since_s - t0) / period + 1e-6) + 1
        return t0 + k * period

    def _starts_loop(self, t_s: float) -> bool:
        if self._loop is None:
            return False
        t0, period = self._loop
        phase = (t_s - t0) / period
        return abs(phase - round(phase)) * period < _LOOP_TOLERANCE_S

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
            e_rms_mm=MM_PER_M * math.sqrt(self._sum_e2 / self._n) if self._n else 0.0,
            e_max_mm=MM_PER_M * self._e_max,
            p_used_kw=(self._energy_kj - self._start_energy_kj) / span if span > 0 else 0.0,
            n_shift=self._shifts - self._start_shifts,
        )

    def prepend(self, earlier: list[Trial]) -> None:
        """Put ``earlier`` tries (kept by the job API) before this session's ones; all
        are numbered anew."""
        tries = [*earlier, *self.trials][-MAX_TRIALS:]
        self.trials = [replace(t, number=i) for i, t in enumerate(tries, start=1)]

    def _finish(self, whole: bool = False) -> None:
        if self._config is not None and self.duration_s >= MIN_TRIAL_S and self._n:
            trial = self.current()
            self.trials.append(replace(trial, whole=whole))
            del self.trials[:-MAX_TRIALS]
