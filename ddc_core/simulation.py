"""Batch runs: ``simulate(config)`` runs a :class:`~ddc_core.engine.ClosedLoop` to its end.

``simulate(config)`` is deterministic: the same config gives the same result bit for
bit, and the live dashboard's loop (the same engine) gives the same samples.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .config import SimulationConfig
from .controllers.base import Controller
from .engine import RECORD_PERIOD_S, ClosedLoop, build_controller
from .engine_record import FullRecorder
from .results import SimulationResult, TimeSeries

__all__ = ["simulate", "build_controller", "RECORD_PERIOD_S"]

ProgressCallback = Callable[[float], None]


def simulate(
    config: SimulationConfig,
    controller: Controller | None = None,
    progress: ProgressCallback | None = None,
    should_stop: Callable[[], bool] | None = None,
    fused: bool = True,
) -> SimulationResult:
    """Run ``config`` closed loop and return its :class:`SimulationResult`.

    Parameters
    ----------
    config : SimulationConfig
        The validated run description.
    controller : Controller, optional
        A controller object; by default the one ``config.controller`` describes.
    progress : callable, optional
        Called with the finished fraction 0..1, at most about 20 times a second.
    should_stop : callable, optional
        Polled between kernel calls (a stop lands within about 20 ms of wall time, or
        one controller step); returning True ends the run as "cancelled".
    fused : bool
        Let the built-in PID+FSA run its loop in one numba kernel (same numbers, faster).

    Returns
    -------
    SimulationResult
        Status, metrics and time series. A run that leaves the stroke stops there and
        says so in ``status`` and ``message``.
    """
    loop = ClosedLoop(config, controller, fused=fused)
    reporter = _Progress(progress, loop.end_t_s)
    wall0 = time.perf_counter()
    loop.advance(loop.end_t_s, should_stop=should_stop, progress=reporter)
    wall = time.perf_counter() - wall0
    reporter.finish()
    recorder = loop.recorder
    assert isinstance(recorder, FullRecorder)
    series = _output_series(loop, recorder)
    return SimulationResult(config, loop.status, loop.message, loop.metrics(wall), series)


class _Progress:
    """Throttled progress reporting, as a fraction of ``end_s``."""

    def __init__(self, callback: ProgressCallback | None, end_s: float):
        self.callback = callback
        self.end_s = max(end_s, 1e-12)
        self.last = 0.0

    def __call__(self, t_s: float) -> None:
        now = time.perf_counter()
        if self.callback is not None and now - self.last >= 0.05:
            self.last = now
            self.callback(min(t_s / self.end_s, 1.0))

    def finish(self) -> None:
        if self.callback is not None:
            self.callback(1.0)


def _output_series(loop: ClosedLoop, recorder: FullRecorder) -> TimeSeries:
    """The recorded samples at the config's output rate, with per-line powers."""
    plant = loop.plant
    n, m = plant.n_chambers, plant.n_lines
    t_all, x_ref_all, rows, levels_all = recorder.table()
    # Row 0 is the start; then every `every`-th recorded sample.
    every = max(1, int(round(1.0 / loop.config.output_rate_hz / loop.record_interval_s)))
    pick = np.concatenate([[0], np.arange(every, len(t_all), every)])
    table, t_out = rows[pick], t_all[pick]
    series = {
        "t_s": t_out,
        "x_ref_m": x_ref_all[pick],
        "x_m": table[:, 0],
        "v_m_s": table[:, 1],
        "level": levels_all[pick].astype(float),
        "force_n": table[:, 2],
    }
    for i in range(n):
        series[f"p{i + 1}_pa"] = table[:, 3 + i]
    dt_out = np.diff(t_out, prepend=0.0)
    dt_out[0] = 1.0
    for j in range(m):
        series[f"power{j + 1}_w"] = np.diff(table[:, 3 + n + j], prepend=0.0) / dt_out
    series["power_w"] = sum(series[f"power{j + 1}_w"] for j in range(m))
    return TimeSeries(series)
