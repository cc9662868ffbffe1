"""The budget that refuses too costly runs, at submission, with the core's cost model.

:func:`ddc_core.cost.estimate_cost` prices a run (plant steps, controller steps, CPU
seconds of work from the levels, horizon, solver and budgets, memory); each figure is
compared with its limit in :class:`server.settings.Settings` (the work with
``max_run_work_s``, by default the per-run wall-clock limit: a run priced above it
would only be stopped there).
The first one over is answered 422 naming the field that drives it, the estimate and the
limit.
"""

from __future__ import annotations

from ddc_core import SimulationConfig
from ddc_core.cost import Budget, RunCost, estimate_cost, first_excess

from .limits import limit_error
from .settings import Settings

__all__ = ["budget_of", "check_cost"]


def budget_of(settings: Settings) -> Budget:
    """The core's :class:`~ddc_core.cost.Budget` for this server's limits."""
    return Budget(
        max_plant_steps=settings.max_plant_steps,
        max_controller_steps=settings.max_controller_steps,
        max_work_s=settings.max_run_work_s,
        max_memory_bytes=settings.max_run_memory_bytes,
    )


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
    excess = first_excess(config, cost, budget_of(settings))
    if excess is not None:
        raise limit_error(
            [*loc, *excess.field.split(".")],
            f"{excess.message} on this server",
            excess.estimate,
            excess.limit,
        )
    return cost
