"""Run a study on any executor: every draw with every controller, stored as they finish.

The executor is anything with ``concurrent.futures``' ``submit``: the local process
pool of :mod:`ddc_core.sweeps` or a Dask client's executor. At most ``in_flight`` runs
are submitted at a time, so a 10,000-draw study neither floods the scheduler nor loses
more than those runs to a kill; the store (:class:`StudyStore`) is the source of truth.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .spec import StudySpec
from .store import StudyStore

__all__ = ["StudyRun", "run_study", "run_study_point", "RESULT_FIELDS"]

#: The per-run figures a study stores (units in the names).
RESULT_FIELDS = (
    "status",
    "p_used_kw",
    "e_mse_mm2",
    "e_max_mm",
    "band_violation_s",
    "stroke_exceeded",
    "unproven_steps",
    "infeasible_steps",
    "n_shift",
    "wall_time_s",
)


def run_study_point(config_json: str, band_m: float) -> dict:
    """Simulate one run of a study and return its figures (picklable, for any executor).

    ``band_violation_s`` is the time, at the config's output rate, with abs(e) > band_m.
    """
    from ..config import SimulationConfig
    from ..simulation import simulate
    from ..status import RunStatus

    config = SimulationConfig.model_validate_json(config_json)
    result = simulate(config)
    m, series = result.metrics, result.timeseries
    error = np.abs(series["x_ref_m"] - series["x_m"])
    stats = m.controller
    return {
        "status": str(result.status),
        "p_used_kw": m.p_used_kw,
        "e_mse_mm2": m.e_mse_mm2,
        "e_max_mm": m.e_max_mm,
        "band_violation_s": float(np.count_nonzero(error > band_m) / config.output_rate_hz),
        "stroke_exceeded": result.status == RunStatus.STROKE_EXCEEDED,
        "unproven_steps": int(stats.get("unproven_steps", 0)),
        "infeasible_steps": int(stats.get("infeasible_steps", 0)),
        "n_shift": m.n_shift,
        "wall_time_s": m.wall_time_s,
    }


@dataclass
class StudyRun:
    """What one call of :func:`run_study` did."""

    total: int
    skipped: int
    ran: int
    cancelled: bool
    wall_s: float

    @property
    def complete(self) -> bool:
        """True when every run of the study is stored."""
        return self.skipped + self.ran == self.total


def run_study(
    spec: StudySpec,
    out_dir: Path,
    executor: Executor,
    in_flight: int = 64,
    progress: Callable[[int, int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    executor_name: str = "local",
) -> StudyRun:
    """Run the runs of ``spec`` not yet in ``out_dir``'s store, storing each as it ends.

    Parameters
    ----------
    spec : StudySpec
        The study.
    out_dir : Path
        Its folder; ``study.sqlite`` there is made or resumed.
    executor : Executor
        Where the runs go (``submit`` returning ``concurrent.futures.Future``).
    in_flight : int
        Most runs submitted and not yet stored at any time.
    progress : callable, optional
        ``progress(stored, total)`` after each stored run (and once at the start).
    should_stop : callable, optional
        Polled between finished runs; True cancels what is queued and returns.
    executor_name : str
        How the report names the executor (``local, 2 workers``, ``dask://...``).

    Returns
    -------
    StudyRun
        Counts of the runs skipped (stored before), run now, and whether it was cancelled.
    """
    start = time.perf_counter()
    store = StudyStore(out_dir, spec)
    try:
        done = store.done()
        todo = [
            (draw, label)
            for draw in range(spec.draws)
            for label in spec.controllers
            if (draw, label) not in done
        ]
        total, skipped = spec.run_count, len(done)
        stored = skipped
        if progress is not None:
            progress(stored, total)
        pending: dict[Future, tuple[int, str]] = {}
        queue = iter(todo)
        cancelled = False
        try:
            while True:
                while len(pending) < in_flight and not cancelled:
                    item = next(queue, None)
                    if item is None:
                        break
                    config = spec.config(*item).model_dump_json()
                    pending[executor.submit(run_study_point, config, spec.band_m)] = item
                if not pending:
                    break
                finished, _ = wait(list(pending), timeout=0.2, return_when=FIRST_COMPLETED)
                for future in finished:
                    draw, label = pending.pop(future)
                    store.add(draw, label, future.result())
                    stored += 1
                    if progress is not None:
                        progress(stored, total)
                if not cancelled and should_stop is not None and should_stop():
                    cancelled = True
                    for future in list(pending):
                        if future.cancel():
                            pending.pop(future)
        finally:
            for future in pending:
                future.cancel()
            store.end_session(stored - skipped, executor_name)
        return StudyRun(total, skipped, stored - skipped, cancelled, time.perf_counter() - start)
    finally:
        store.close()
