"""Parameter sweeps: expand a grid over a base config, run it on any executor, Pareto fronts.

A grid maps dotted field paths of :class:`SimulationConfig` (``"controller.w4"``,
``"plant.kind"``, ``"controller.horizon_s"``) to lists of values; the sweep is their
cartesian product. The executor is anything with ``concurrent.futures``' ``submit``: a
local process pool here, the server's pool or a Dask client elsewhere.
"""

from __future__ import annotations

import itertools
import multiprocessing
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from .config import SimulationConfig

__all__ = [
    "MAX_SWEEP_POINTS",
    "apply_overrides",
    "expand_grid",
    "pareto_front",
    "run_point",
    "run_many",
    "sweep",
    "SweepPoint",
    "local_executor",
    "pool_context",
]

MAX_SWEEP_POINTS = 2000


def apply_overrides(base: SimulationConfig, overrides: dict[str, Any]) -> SimulationConfig:
    """``base`` with each dotted-path field replaced, validated as a whole.

    Raises
    ------
    ValueError
        Naming the path when it does not exist; pydantic's ValidationError (naming the
        field) when a value is out of range.
    """
    data = base.model_dump(mode="json")
    if "controller.kind" in overrides:
        # A new controller kind starts from that kind's defaults.
        data["controller"] = {"kind": overrides["controller.kind"]}
    for path, value in overrides.items():
        node: Any = data
        *parents, leaf = path.split(".")
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        fresh_controller = parents == ["controller"] and "controller.kind" in overrides
        if not isinstance(node, dict) or (leaf not in node and not fresh_controller):
            raise ValueError(f"{path}: no such field")
        node[leaf] = value
    return SimulationConfig.model_validate(data)


def expand_grid(
    base: SimulationConfig, grid: dict[str, Sequence[Any]], max_points: int = MAX_SWEEP_POINTS
) -> list[tuple[dict, SimulationConfig]]:
    """All (overrides, config) pairs of the cartesian product of ``grid`` over ``base``."""
    if not grid:
        raise ValueError("grid: give at least one parameter with a list of values")
    for path, values in grid.items():
        if not isinstance(values, (list, tuple)) or len(values) == 0:
            raise ValueError(f"grid.{path}: needs a non-empty list of values")
    count = 1
    for values in grid.values():
        count *= len(values)
    if count > max_points:
        raise ValueError(f"grid: {count} points, more than the allowed {max_points}")
    keys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        overrides = dict(zip(keys, combo, strict=False))
        try:
            points.append((overrides, apply_overrides(base, overrides)))
        except ValidationError as exc:
            raise ValueError(f"grid point {overrides}: {exc.errors()[0]['msg']}") from exc
    return points


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points (energy, error) that no other point beats in both, by energy."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best_error = [], float("inf")
    for i in order:
        if points[i][1] < best_error:
            front.append(i)
            best_error = points[i][1]
    return front


def run_point(config_json: str) -> dict:
    """Simulate one JSON config and return its summary (picklable, for any executor)."""
    from .simulation import simulate

    result = simulate(SimulationConfig.model_validate_json(config_json))
    return result.summary()


@dataclass
class SweepPoint:
    """One finished grid point."""

    overrides: dict
    config: SimulationConfig
    summary: dict


def local_executor(
    workers: int | None = None, initializer: Callable | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A process pool with the forkserver start method (safe beside threads).

    ``initializer(*initargs)`` runs once in each worker; ``initargs`` may hold queues
    made by :func:`pool_context`, since they reach the workers as they start. Workers
    ignore SIGINT: a Ctrl-C is their parent's to handle (see :mod:`ddc_core.stops`).
    """
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=pool_context(),
        initializer=_start_worker,
        initargs=(initializer, initargs),
    )


def _start_worker(initializer: Callable | None, initargs: tuple) -> None:
    from .stops import ignore_sigint

    ignore_sigint()
    if initializer is not None:
        initializer(*initargs)


def pool_context():
    """The multiprocessing context of :func:`local_executor` and the server's workers.

    Forkserver where the platform has it (else spawn), preloading :mod:`ddc_core.pool_preload`
    (after ``__main__``, Python's own default): its workers fork with the kernels loaded.
    Called in the main thread, it starts the forkserver ignoring SIGINT, a disposition the
    forkserver keeps from its first instruction and hands to every worker it forks.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["__main__", "ddc_core.pool_preload"])
    if threading.current_thread() is threading.main_thread():
        from multiprocessing import forkserver

        from .stops import sigint_ignored

        with sigint_ignored():
            forkserver.ensure_running()
    return context


def run_many(
    configs: Sequence[SimulationConfig],
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Simulate ``configs`` on ``executor`` (default: a local process pool); summaries in order.

    ``progress(done, total)`` is called as runs finish.
    """
    own = executor is None
    executor = executor or local_executor()
    try:
        futures = {
            executor.submit(run_point, cfg.model_dump_json()): i for i, cfg in enumerate(configs)
        }
        summaries: list[dict] = [{}] * len(configs)
        for done, future in enumerate(as_completed(futures), start=1):
            summaries[futures[future]] = future.result()
            if progress is not None:
                progress(done, len(configs))
    finally:
        if own:
            executor.shutdown()
    return summaries


def sweep(
    base: SimulationConfig,
    grid: dict[str, Sequence[Any]],
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SweepPoint]:
    """Run every point of ``grid`` over ``base``; see :func:`run_many`."""
    points = expand_grid(base, grid)
    summaries = run_many([cfg for _, cfg in points], executor, progress)
    return [SweepPoint(o, c, s) for (o, c), s in zip(points, summaries, strict=False)]
