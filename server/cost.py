"""What one run costs, estimated at submission, and the budget that refuses too costly runs.

A run's work is its plant steps (``duration / plant.step_s``), its controller samples
(``duration / controller.sample_time_s``) times the solver's work per sample, and the
memory of what it records. Each figure is compared with its limit in
:class:`server.settings.Settings`; the first one over is answered 422 naming the field
that drives it, the estimate and the limit. Figures are computed in floating point, so
``step_s = 1e-300`` gives a huge estimate (refused), never an overflow.
"""

from __future__ import annotations

from dataclasses import dataclass

from ddc_core import SimulationConfig
from ddc_core.simulation import RECORD_PERIOD_S

from .limits import limit_error
from .settings import Settings

__all__ = ["RunCost", "estimate_cost", "check_cost", "EXACT_NODES_PER_STEP_POWER"]

EXACT_NODES_PER_STEP_POWER = 3
"""The exact solver's typical nodes per sample, N ** 3 (measured medians and maxima are
below it up to N = 15, see docs/mpc.md); a ``node_budget`` replaces the guess by a bound."""

_BYTES_PER_CONTROLLER_STEP = 48  # reference samples and per-step timing
_BYTES_PER_OUTPUT_VALUE = 8 * 3  # the series, its float32 planes and the npz buffer
_BYTES_PER_TRAJECTORY_SAMPLE = 200  # the validated (t, x) tuples and their spline


@dataclass(frozen=True)
class RunCost:
    """The estimated cost of one run (floats: estimates may be astronomically large)."""

    duration_s: float
    plant_steps: float
    controller_steps: float
    solver_work: float
    memory_bytes: float


def _duration_s(config: SimulationConfig) -> float:
    if config.duration_s is not None:
        return config.duration_s
    traj = config.trajectory
    if traj.samples is not None:
        return float(traj.samples[-1][0])
    return float(sum(s.duration_s for s in traj.resolved_segments()))


def estimate_cost(config: SimulationConfig) -> RunCost:
    """The work and memory ``config`` would take (see the module docstring)."""
    duration = _duration_s(config)
    step = config.plant.resolved_step_s
    ctrl = config.controller
    plant_steps = duration / step
    controller_steps = duration / ctrl.sample_time_s
    if ctrl.kind == "pid":
        solver_work = 0.0
    else:
        n = float(ctrl.horizon_steps)
        if ctrl.solver == "de":
            per_step = (ctrl.de_maxiter + 1.0) * ctrl.de_popsize * n * n
        else:
            nodes = (
                float(ctrl.node_budget)
                if ctrl.node_budget is not None
                else n**EXACT_NODES_PER_STEP_POWER
            )
            per_step = nodes * n
        solver_work = controller_steps * per_step
    columns = 6 + 2 * len(config.system.chamber_areas_m2) + len(config.system.line_pressures_pa)
    recorded_rows = duration / max(RECORD_PERIOD_S, step)
    output_rows = duration * config.output_rate_hz
    samples = len(config.trajectory.samples or ())
    memory = (
        controller_steps * _BYTES_PER_CONTROLLER_STEP
        + recorded_rows * columns * 8
        + output_rows * columns * _BYTES_PER_OUTPUT_VALUE
        + samples * _BYTES_PER_TRAJECTORY_SAMPLE
    )
    return RunCost(duration, plant_steps, controller_steps, solver_work, memory)


def _solver_field(config: SimulationConfig) -> str:
    ctrl = config.controller
    if ctrl.kind != "pid" and ctrl.solver == "de":
        return "controller.de_maxiter"
    return "controller.node_budget"


def check_cost(config: SimulationConfig, settings: Settings, loc: list) -> RunCost:
    """422 naming the field when ``config`` is empty or exceeds the budget; else its cost.

    Parameters
    ----------
    config : SimulationConfig
    settings : Settings
        The limits.
    loc : list
        Where the config sits in the body (``[]`` for a run, ``["points"]`` in a sweep).
    """
    traj = config.trajectory
    if traj.segments is not None and not traj.segments:
        raise limit_error(
            [*loc, "trajectory", "segments"],
            "trajectory.segments: needs at least one segment (or leave it out "
            "for the default trajectory)",
            [],
            1,
        )
    if traj.samples is not None and len(traj.samples) > settings.max_trajectory_samples:
        raise limit_error(
            [*loc, "trajectory", "samples"],
            f"trajectory.samples: {len(traj.samples)} samples, more than this "
            f"server's limit of {settings.max_trajectory_samples}",
            len(traj.samples),
            settings.max_trajectory_samples,
        )
    cost = estimate_cost(config)
    step = config.plant.resolved_step_s
    if cost.duration_s < step:
        raise limit_error(
            [*loc, "duration_s"],
            f"duration_s: the run lasts {cost.duration_s:g} s, less than one "
            f"plant step ({step:g} s)",
            cost.duration_s,
            step,
        )
    if cost.duration_s > settings.max_duration_s:
        raise limit_error(
            [*loc, "duration_s"],
            f"duration_s: simulated duration {cost.duration_s:g} s is above "
            f"this server's limit of {settings.max_duration_s:g} s",
            cost.duration_s,
            settings.max_duration_s,
        )
    checks = (
        ("plant.step_s", "plant steps", cost.plant_steps, settings.max_plant_steps),
        (
            "controller.sample_time_s",
            "controller steps",
            cost.controller_steps,
            settings.max_controller_steps,
        ),
        (
            _solver_field(config),
            "solver work (horizon-step evaluations)",
            cost.solver_work,
            settings.max_solver_work,
        ),
        (
            "duration_s",
            "estimated memory in bytes",
            cost.memory_bytes,
            settings.max_run_memory_bytes,
        ),
    )
    for field, what, estimate, limit in checks:
        if estimate > limit:
            path = field.split(".")
            raise limit_error(
                [*loc, *path],
                f"{field}: this run needs about {estimate:.3g} {what}, more "
                f"than this server's budget of {limit:.3g}",
                estimate,
                limit,
            )
    return cost
