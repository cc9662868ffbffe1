"""What the e(t) chart draws, from the sample window and the settings in effect over it.

The chart answers "where did e leave the band, at the controller's samples or between
them?": the +-delta band is drawn at the delta in effect at each time (none where MPC2
was not in effect), the "beyond band" trace only where abs(e) > delta, and a mark at
each controller sample (MPC's T_s; the recorded sample nearest to it, within half a
record period). Series hold NaN where they have nothing to draw; uPlot skips those
points, and the y-range is set here (symmetric, wide enough for e and the band), since
uPlot's own autoscale fails on NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ddc_core.config import Mpc2Config
from ddc_core.units import MM_PER_M

from .live import SettingsSpan

__all__ = ["ErrorChart", "error_chart", "nice_limit"]

_NICE = (1.0, 2.0, 3.0, 5.0)


@dataclass(frozen=True)
class ErrorChart:
    """The chart's series (mm, over ``t_s``) and its y-limit (mm)."""

    t_s: np.ndarray
    e_mm: np.ndarray
    upper_mm: np.ndarray
    lower_mm: np.ndarray
    beyond_mm: np.ndarray
    samples_mm: np.ndarray
    y_limit_mm: float

    @property
    def series(self) -> tuple[np.ndarray, ...]:
        """The data tuple of the uPlot chart (x first)."""
        return (
            self.t_s,
            self.e_mm,
            self.upper_mm,
            self.lower_mm,
            self.beyond_mm,
            self.samples_mm,
        )


def nice_limit(value: float) -> float:
    """The smallest of 1, 2, 3, 5 x 10^k at or above ``value`` (at least 1)."""
    value = max(value, 1.0)
    decade = 10.0 ** math.floor(math.log10(value))
    return next((n * decade for n in _NICE if n * decade >= value - 1e-12), 10.0 * decade)


def error_chart(history: dict[str, np.ndarray], spans: Sequence[SettingsSpan]) -> ErrorChart:
    """The e(t) chart for the window ``history`` under the settings ``spans`` (oldest
    first; the first one holds from before the window)."""
    t = history["t_s"]
    e = (history["x_ref_m"] - history["x_m"]) * MM_PER_M
    starts = np.array([s.start_s for s in spans])
    span_of = np.clip(np.searchsorted(starts, t + 1e-9, side="right") - 1, 0, len(spans) - 1)
    deltas = np.array(
        [
            s.config.controller.delta_m * MM_PER_M
            if isinstance(s.config.controller, Mpc2Config)
            else math.nan
            for s in spans
        ]
    )
    delta = deltas[span_of] if t.size else np.zeros(0)
    outside = np.abs(e) > delta  # False where delta is NaN
    beyond = np.where(outside, e, math.nan)
    samples = np.full_like(e, math.nan)
    if t.size > 1:
        half = 0.5 * float(np.median(np.diff(t)))
        for k, span in enumerate(spans):
            c = span.config.controller
            if c.kind == "pid":
                continue
            begin = max(span.start_s, float(t[0]))
            end = spans[k + 1].start_s if k + 1 < len(spans) else float(t[-1])
            first = math.ceil((begin - span.controller_t0_s) / c.sample_time_s - 1e-9)
            last = math.floor((end - span.controller_t0_s) / c.sample_time_s + 1e-9)
            instants = span.controller_t0_s + c.sample_time_s * np.arange(first, last + 1)
            index = np.clip(np.searchsorted(t, instants), 0, t.size - 1)
            before = np.clip(index - 1, 0, t.size - 1)
            index = np.where(
                np.abs(t[before] - instants) < np.abs(t[index] - instants), before, index
            )
            near = np.abs(t[index] - instants) <= half + 1e-9
            samples[index[near]] = e[index[near]]
    finite = delta[np.isfinite(delta)]
    reach = max(
        float(np.abs(e).max()) if e.size else 0.0,
        1.25 * float(finite.max()) if finite.size else 0.0,
    )
    return ErrorChart(t, e, delta, -delta, beyond, samples, nice_limit(1.1 * reach))


def _nearest(t: np.ndarray, instants: np.ndarray) -> np.ndarray:
    """The index of the sample of ``t`` (ascending) nearest to each of ``instants``."""
    after = np.clip(np.searchsorted(t, instants), 0, t.size - 1)
    before = np.clip(after - 1, 0, t.size - 1)
    return np.where(np.abs(t[before] - instants) < np.abs(t[after] - instants), before, after)
