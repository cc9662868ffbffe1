"""Compiling the numba kernels ahead, and saying so when a first run has to.

The plants, the fused PID+FSA loops, the position sensor and the exact MPC solver are
``numba.njit(cache=True)`` kernels: a process that finds them in numba's on-disk cache loads
them in well under a second; one that does not compiles them first, which takes many times
longer. Each
:class:`WarmupTask` is a short run that compiles one group of kernels, and names the kernels
that Python calls directly.

A group is **cold** when one of its kernels has no valid entry in numba's cache index
(the ``.nbi`` file is missing, was written by another numba version, or belongs to an older
source file: numba's own test, read through :mod:`ddc_core.numba_cache`). ``warm(tasks, stream)``
runs the cold tasks, with one line of progress on ``stream``; ``ddc warmup`` runs them all;
``load_cached()`` runs only the warm ones (the worker pools' preload, see ``pool_preload``).
With two cores or more the tasks run in two fresh processes, the solver's (by far the
longest compile) first, so the wait is about the solver's compile alone (each process writes its
kernels' cache files, which numba replaces atomically).
When the index file is plainly absent from the folder numba will use (the usual first run),
the line starts before numba is even imported, so it comes within moments of the start.
Where numba's cache internals differ from what this module expects, a group counts as
warm and numba compiles silently, as it would without this module.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import cache
from importlib import import_module
from pathlib import Path
from typing import Any, TextIO

from . import numba_cache

__all__ = ["NOTICE", "TASKS", "WarmupTask", "cache_folder", "load_cached", "tasks_for", "warm"]

NOTICE = "compiling solver kernels, first run only..."


@dataclass(frozen=True)
class WarmupTask:
    """A short run that compiles one group of kernels.

    Attributes
    ----------
    name : str
        What it compiles, as the progress line shows it.
    config : dict
        The :class:`~ddc_core.config.SimulationConfig` data of the run.
    kernels : tuple of str
        ``"module:function"`` of every kernel of the group that Python calls.
    fused : bool
        Whether PID+FSA may run its fused loop (both loops use the same kernels).
    """

    name: str
    config: dict[str, Any]
    kernels: tuple[str, ...]
    fused: bool = True

    def dispatchers(self) -> list[Any]:
        """The numba dispatchers of :attr:`kernels` (imports their modules)."""
        return [_dispatcher(ref) for ref in self.kernels]

    def is_cold(self) -> bool:
        """True when some kernel of the group would be compiled rather than loaded."""
        return not all(numba_cache.is_cached(kernel) for kernel in self.dispatchers())

    def index_missing(self) -> bool:
        """True when the cache index of the group's first kernel is absent from the folder
        numba uses for it, found without importing numba; False when it is there or the
        folder is unclear."""
        module, _, name = self.kernels[0].partition(":")
        source = Path(__file__).parent.joinpath(*module.split(".")[1:]).with_suffix(".py")
        return numba_cache.index_present(source, name) is False

    def run(self) -> float:
        """Run the task's short simulation, compiling or loading its kernels.

        Returns
        -------
        float
            Seconds it took.
        """
        from .config import SimulationConfig
        from .simulation import simulate

        t0 = time.perf_counter()
        simulate(SimulationConfig.model_validate(self.config), fused=self.fused)
        return time.perf_counter() - t0


_PID = ("ddc_core.controllers.pid:pid_update", "ddc_core.controllers.pid:fsa_select")
_IDEAL = WarmupTask(
    "ideal plant + PID+FSA",
    {"plant": {"kind": "ideal"}, "duration_s": 0.1},
    ("ddc_core.engine_pid:_pid_block_ideal", "ddc_core.plant_kernels:advance_ideal", *_PID),
)
_HYDRAULIC = WarmupTask(
    "hydraulic plant + PID+FSA",
    {"plant": {"kind": "hydraulic"}, "duration_s": 0.1},
    (
        "ddc_core.engine_pid:_pid_block_hydraulic",
        "ddc_core.plant_kernels:advance_hydraulic",
        *_PID,
    ),
)
# The fused loops read the sensor inside their own kernels; the step-by-step path (every
# controller but the fused PID+FSA) calls the sensor's kernels from Python.
_SENSOR = WarmupTask(
    "position sensor",
    {"sensor": {"position_noise_m": 1e-5}, "duration_s": 0.1},
    ("ddc_core.measurement:_feed", "ddc_core.measurement:sensor_seen"),
    fused=False,
)
_SOLVER = WarmupTask(
    "MPC exact solver",
    {"controller": {"kind": "mpc1"}, "duration_s": 0.2},
    ("ddc_core.mpc.exact:solve_kernel", "ddc_core.plant_kernels:advance_ideal"),
)
TASKS = (_IDEAL, _HYDRAULIC, _SENSOR, _SOLVER)


def tasks_for(
    plant_kind: str, controller_kind: str, sensed: bool = False
) -> tuple[WarmupTask, ...]:
    """The tasks a run of ``plant_kind`` under ``controller_kind`` needs, with the
    sensor's when it is ``sensed`` (:attr:`~ddc_core.config.SimulationConfig.sensed`)."""
    # The lag plant runs through the ideal plant's kernel (advance_ideal hands over to it).
    plant = _HYDRAULIC if plant_kind == "hydraulic" else _IDEAL
    sensor = (_SENSOR,) if sensed else ()
    return (plant, *sensor) if controller_kind == "pid" else (plant, *sensor, _SOLVER)


@cache
def _dispatcher(ref: str) -> Any:
    module, _, name = ref.partition(":")
    return getattr(import_module(module), name)


def load_cached(tasks: tuple[WarmupTask, ...] = TASKS) -> list[str]:
    """Load the kernels of each task that is not cold into this process; compile nothing.

    Returns
    -------
    list of str
        The names of the tasks loaded.
    """
    warm_tasks = [task for task in tasks if not task.is_cold()]
    for task in warm_tasks:
        task.run()
    return [task.name for task in warm_tasks]


def cache_folder() -> str | None:
    """Where numba keeps this package's compiled kernels (None when unknown)."""
    kernel = TASKS[0].dispatchers()[0]
    return numba_cache.cache_folder(kernel)


def warm(
    tasks: tuple[WarmupTask, ...],
    stream: TextIO,
    only_cold: bool = True,
    notice: str = NOTICE,
    jobs: int | None = None,
) -> float:
    """Run ``tasks`` (only the cold ones by default) with one line of progress.

    Parameters
    ----------
    tasks : tuple of WarmupTask
        The groups to compile.
    stream : file
        Where the line goes (stderr for the commands): ``notice``, then each task's name
        and seconds as it finishes, then the total.
    only_cold : bool
        Skip the tasks whose kernels are all cached; print nothing when none is cold.
    notice : str
        The line's opening words.
    jobs : int, optional
        Processes to compile in (default: the cores, at most 2: the solver's compile
        and the plants' together take about as long as the solver's alone). With one,
        or one task, the tasks run in this process, which then holds their kernels.

    Returns
    -------
    float
        Seconds spent.
    """
    # Say it before importing numba when the cache plainly lacks a kernel (the common
    # first run); otherwise after numba's own test.
    early = only_cold and any(task.index_missing() for task in tasks)
    if early:
        stream.write(notice)
        stream.flush()
    todo = [task for task in tasks if not only_cold or task.is_cold()]
    if not todo:
        if early:  # not reached with numba's usual cache locations
            stream.write(" nothing to compile\n")
        return 0.0
    if not early:
        stream.write(notice)
        stream.flush()
    t0 = time.perf_counter()
    jobs = jobs or min(2, os.cpu_count() or 1)
    for number, (task, seconds) in enumerate(_run_all(todo, jobs), start=1):
        stream.write(f" [{number}/{len(todo)}] {task.name} {seconds:.1f} s")
        stream.flush()
    total = time.perf_counter() - t0
    stream.write(f"; done in {total:.1f} s\n")
    stream.flush()
    return total


def _run_all(tasks: list[WarmupTask], jobs: int) -> Iterator[tuple[WarmupTask, float]]:
    """Each task with its seconds, in the order they finish."""
    if jobs == 1 or len(tasks) == 1:
        for task in tasks:
            yield task, task.run()
        return
    # Fresh interpreters ("spawn"): the calling process may hold threads (the API's).
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=context) as pool:
        # Last first: TASKS ends with the solver; the other groups share one process after it.
        running = {pool.submit(task.run): task for task in reversed(tasks)}
        for done in as_completed(running):
            yield running[done], done.result()
