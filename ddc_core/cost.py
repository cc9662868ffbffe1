"""What one run costs, estimated before it starts: work in CPU seconds, counts and memory.

The estimate prices what the engine and the solver do. Plant steps cost a fixed time each
(per plant kind), controller samples a fixed time each; an MPC step adds the work that
grows with the number of force levels K (the K x K shift-loss table the step builds, and
once per run the tables it is built from) and the solver's work:

* exact (branch and bound): nodes x (a constant + K children), nodes growing with the
  horizon as measured on a move: MPC1 :data:`NODES_AT_ZERO` x exp(:data:`NODES_PER_STEP`
  x N), MPC2 (whose band prunes harder) :data:`MPC2_NODES_PER_N2` x N^2; a ``node_budget``
  caps them;
* differential evolution: a constant per step, (``de_maxiter`` + 1) x ``de_popsize`` x N
  evaluations, each a constant plus N stage evaluations, and per generation a constant
  plus one for each pair of its P = ``de_popsize`` x N members (scipy draws each
  member's donors from the whole population);
* with ``time_budget_s``, no step's solve is priced above it.

The constants are calibrated on measured runs (``benchmarks/cost.py`` prints estimate
against measured CPU seconds per config of a grid over K = 8..4,096, N = 1..50, both
solvers and every plant); ``tests/core/test_cost.py`` holds the estimate within
:data:`CALIBRATION_FACTOR` of the measurement over such a grid. Figures are floats, so
``step_s = 1e-300`` gives a huge estimate (refused), never an overflow.

:func:`first_excess` compares an estimate with a :class:`Budget`; the job API and
``ddc simulate`` refuse a run with its answer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from .config import PidFsaConfig, SimulationConfig

__all__ = [
    "RunCost",
    "Budget",
    "DEFAULT_BUDGET",
    "Excess",
    "estimate_cost",
    "first_excess",
    "measured_work_s",
    "warm_up",
    "short_run",
    "calibration_grid",
    "SYSTEMS_BY_LEVELS",
    "CALIBRATION_FACTOR",
    "NODES_AT_ZERO",
    "NODES_PER_STEP",
    "MPC2_NODES_PER_N2",
]

CALIBRATION_FACTOR = 5.0
"""The estimate stays within this factor of the measured CPU seconds, either way, over
the calibration grid (``tests/core/test_cost.py``)."""

NODES_AT_ZERO = 6.0
NODES_PER_STEP = 0.25
"""MPC1's exact solver nodes per sample: NODES_AT_ZERO x exp(NODES_PER_STEP x N)."""
MPC2_NODES_PER_N2 = 2.0
"""MPC2's exact solver nodes per sample: MPC2_NODES_PER_N2 x N^2."""

_RUN_S = 2e-3  # building the loop and its records
_PLANT_STEP_S = {"ideal": 0.5e-6, "lag": 0.6e-6, "hydraulic": 0.6e-6}
_PID_STEP_S = 0.1e-6
_MPC_STEP_S = 90e-6  # problem build, bookkeeping
_TABLE_ENTRY_S = 6e-9  # per K^2 entry, every MPC step (the shift table at x, the bounds)
_TABLE_SETUP_ENTRY_S = 1e-7  # per K^2 entry, once (the tables at x = 0 and their slope)
_NODE_S = 0.4e-6
_NODE_LEVEL_S = 5e-9  # per child of a node: one per level
_DE_CALL_S = 2.5e-3
_DE_EVALUATION_S = 10e-6
_DE_STAGE_S = 0.2e-6
_DE_GENERATION_S = 100e-6
_DE_PAIR_S = 6e-9

_BYTES_PER_CONTROLLER_STEP = 48  # reference samples and per-step timing
_BYTES_PER_OUTPUT_VALUE = 8 * 3  # the series, its float32 planes and the npz buffer
_BYTES_PER_TRAJECTORY_SAMPLE = 200  # the validated (t, x) tuples and their spline
_BYTES_PER_TABLE_ENTRY = 8 * 4  # the shift tables at 0, their slope, at x, a temporary


@dataclass(frozen=True)
class RunCost:
    """The estimated cost of one run (floats: estimates may be astronomically large)."""

    duration_s: float
    plant_steps: float
    controller_steps: float
    work_s: float
    memory_bytes: float


@dataclass(frozen=True)
class Budget:
    """The most one run may cost; ``None`` leaves a figure unlimited."""

    max_plant_steps: float | None = None
    max_controller_steps: float | None = None
    max_work_s: float | None = None
    max_memory_bytes: float | None = None


DEFAULT_BUDGET = Budget(
    max_plant_steps=100_000_000,
    max_controller_steps=10_000_000,
    max_work_s=300.0,
    max_memory_bytes=1 << 30,
)
"""The job API's default limits (``ddc serve``), which ``ddc simulate`` applies too."""


@dataclass(frozen=True)
class Excess:
    """The first figure of a run over its budget: the field that drives it, and why."""

    field: str
    message: str
    estimate: float
    limit: float


def _duration_s(config: SimulationConfig) -> float:
    if config.duration_s is not None:
        return config.duration_s
    traj = config.trajectory
    if traj.samples is not None:
        return float(traj.samples[-1][0])
    return float(sum(s.duration_s for s in traj.resolved_segments()))


def _solver_step_s(config: SimulationConfig) -> float:
    """CPU seconds of one MPC step's solve."""
    ctrl = config.controller
    assert not isinstance(ctrl, PidFsaConfig)
    n = float(ctrl.horizon_steps)
    k = float(config.system.level_count)
    if ctrl.solver == "de":
        generations = ctrl.de_maxiter + 1.0
        evaluations = generations * ctrl.de_popsize * n
        seconds = (
            _DE_CALL_S
            + evaluations * (_DE_EVALUATION_S + n * _DE_STAGE_S)
            + generations * (_DE_GENERATION_S + (ctrl.de_popsize * n) ** 2 * _DE_PAIR_S)
        )
    else:
        if ctrl.kind == "mpc1":
            nodes = NODES_AT_ZERO * math.exp(NODES_PER_STEP * n)
        else:
            nodes = MPC2_NODES_PER_N2 * n * n
        if ctrl.node_budget is not None:
            nodes = min(nodes, float(ctrl.node_budget))
        seconds = nodes * (_NODE_S + k * _NODE_LEVEL_S)
    if ctrl.time_budget_s is not None:
        seconds = min(seconds, ctrl.time_budget_s)
    return seconds


def estimate_cost(config: SimulationConfig) -> RunCost:
    """The CPU seconds, step counts and memory ``config`` would take (module docstring)."""
    from .engine import RECORD_PERIOD_S  # the engine loads numba: only when pricing

    duration = _duration_s(config)
    step = config.plant.resolved_step_s
    ctrl = config.controller
    plant_steps = duration / step
    controller_steps = duration / ctrl.sample_time_s
    k = float(config.system.level_count)
    work = _RUN_S + plant_steps * _PLANT_STEP_S[config.plant.kind]
    table_bytes = 0.0
    if isinstance(ctrl, PidFsaConfig):
        work += controller_steps * _PID_STEP_S
    else:
        work += k * k * _TABLE_SETUP_ENTRY_S
        work += controller_steps * (_MPC_STEP_S + k * k * _TABLE_ENTRY_S + _solver_step_s(config))
        table_bytes = k * k * _BYTES_PER_TABLE_ENTRY
    columns = 6 + 2 * len(config.system.chamber_areas_m2) + len(config.system.line_pressures_pa)
    recorded_rows = duration / max(RECORD_PERIOD_S, step)
    output_rows = duration * config.output_rate_hz
    samples = len(config.trajectory.samples or ())
    memory = (
        controller_steps * _BYTES_PER_CONTROLLER_STEP
        + recorded_rows * columns * 8
        + output_rows * columns * _BYTES_PER_OUTPUT_VALUE
        + samples * _BYTES_PER_TRAJECTORY_SAMPLE
        + table_bytes
    )
    return RunCost(duration, plant_steps, controller_steps, work, memory)


def _work_field(config: SimulationConfig) -> str:
    """The field to name when the work is over budget: what drives it most."""
    ctrl = config.controller
    if isinstance(ctrl, PidFsaConfig):
        return "plant.step_s"
    if ctrl.solver == "de":
        return "controller.de_maxiter"
    if config.system.level_count > 27 and ctrl.horizon_steps <= 10:
        return "system.chamber_areas_m2"
    return "controller.horizon_s"


def first_excess(config: SimulationConfig, cost: RunCost, budget: Budget) -> Excess | None:
    """The first figure of ``cost`` above ``budget`` (None when all are within it)."""
    checks = (
        ("plant.step_s", "plant steps", cost.plant_steps, budget.max_plant_steps, ".3g"),
        (
            "controller.sample_time_s",
            "controller steps",
            cost.controller_steps,
            budget.max_controller_steps,
            ".3g",
        ),
        (
            _work_field(config),
            f"s of CPU ({config.system.level_count} force levels)",
            cost.work_s,
            budget.max_work_s,
            ".3g",
        ),
        ("duration_s", "bytes of memory", cost.memory_bytes, budget.max_memory_bytes, ".3g"),
    )
    for field, what, estimate, limit, fmt in checks:
        if limit is not None and estimate > limit:
            return Excess(
                field,
                f"{field}: this run needs about {estimate:{fmt}} {what}, more than "
                f"the limit of {limit:{fmt}}",
                estimate,
                limit,
            )
    return None


def warm_up() -> None:
    """Load every plant's and solver's kernels, so that measurements price work alone."""
    for name, body in calibration_grid(small=True):
        if "K=27" in name:
            measured_work_s(short_run(body, 1))


def measured_work_s(config: SimulationConfig) -> float:
    """The CPU seconds of this process that simulating ``config`` takes."""
    from .simulation import simulate

    t0 = time.process_time()
    simulate(config)
    return time.process_time() - t0


SYSTEMS_BY_LEVELS: dict[int, dict[str, Any]] = {  # system fields giving K levels
    8: {"line_pressures_pa": [2e6, 18e6]},
    27: {},
    64: {"line_pressures_pa": [2e6, 8e6, 14e6, 18e6]},
    243: {
        "chamber_areas_m2": [235e-4, 122e-4, 87e-4, 60e-4, 40e-4],
        "chamber_directions": [1, -1, -1, 1, -1],
    },
    729: {
        "chamber_areas_m2": [235e-4, 122e-4, 87e-4, 60e-4, 40e-4, 30e-4],
        "chamber_directions": [1, -1, -1, 1, -1, 1],
    },
    4096: {
        "chamber_areas_m2": [235e-4, 122e-4, 87e-4, 60e-4, 40e-4, 30e-4],
        "chamber_directions": [1, -1, -1, 1, -1, 1],
        "line_pressures_pa": [2e6, 8e6, 14e6, 18e6],
    },
}


def _mpc(levels: int, n: int, kind: str = "mpc1", plant: str = "ideal", **ctrl) -> dict:
    controller = {"kind": kind, "sample_time_s": 0.1, "horizon_s": round(0.1 * n, 10), **ctrl}
    return {"system": SYSTEMS_BY_LEVELS[levels], "controller": controller, "plant": {"kind": plant}}


def calibration_grid(small: bool = False) -> Iterator[tuple[str, dict]]:
    """(name, config body) of the calibration grid; ``small`` leaves out the costliest."""
    for plant in ("ideal", "lag", "hydraulic"):
        yield f"pid K=27 {plant}", {"plant": {"kind": plant}}
        yield f"mpc1 exact K=27 N=5 {plant}", _mpc(27, 5, plant=plant)
        yield f"mpc2 de K=27 N=5 {plant}", _mpc(27, 5, "mpc2", plant, solver="de", de_maxiter=5)
    yield "pid K=4096 ideal", {"system": SYSTEMS_BY_LEVELS[4096]}
    for n in (1, 2, 5, 10, 20, 30, 40, 50):
        if n < 50 or not small:
            yield f"mpc1 exact K=27 N={n}", _mpc(27, n)
        yield f"mpc2 exact K=27 N={n}", _mpc(27, n, "mpc2")
    for levels in (8, 64, 243, 729, 4096):
        yield f"mpc1 exact K={levels} N=5", _mpc(levels, 5)
        yield f"mpc1 de K={levels} N=5", _mpc(levels, 5, solver="de", de_maxiter=10, de_popsize=5)
    yield "mpc1 exact K=8 N=20", _mpc(8, 20)
    yield "mpc1 exact K=729 N=10", _mpc(729, 10)
    yield "mpc1 exact K=729 N=10 nodes 200", _mpc(729, 10, node_budget=200)
    yield "mpc1 exact K=4096 N=50 budget 0.05 s", _mpc(4096, 50, time_budget_s=0.05)
    for n in (1, 10, 50):
        yield f"mpc1 de K=27 N={n}", _mpc(27, n, solver="de", de_maxiter=10, de_popsize=5)
    if not small:
        for levels, n in ((4096, 1), (4096, 2), (4096, 10), (8, 50)):
            yield f"mpc1 exact K={levels} N={n}", _mpc(levels, n)
        yield (
            "mpc1 de K=27 N=10 maxiter 50 pop 20",
            _mpc(27, 10, solver="de", de_maxiter=50, de_popsize=20),
        )


def short_run(body: dict, controller_steps: int) -> SimulationConfig:
    """``body`` for ``controller_steps`` samples (of at least 0.1 s) of a move that starts
    at once."""
    config = SimulationConfig.model_validate(
        {**body, "trajectory": {"segments": [{"duration_s": 2.0, "target_m": 0.05}]}}
    )
    step_s = max(config.controller.sample_time_s, 0.1)
    return config.model_copy(update={"duration_s": controller_steps * step_s})
