"""The paper's solver: differential evolution with integrality (scipy), for comparison.

The paper solved each step by differential evolution [10]. Here it is
``scipy.optimize.differential_evolution`` over ``[1, K]^N`` with ``integrality`` on every
variable, seeded, vectorised through :meth:`MpcProblem.evaluate`. MPC2's band enters as
a penalty: the merit is ``J2 + DE_VIOLATION_PENALTY * V`` (V in m), large enough that
any violation outweighs every energy difference, so DE ranks like the exact solver.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import differential_evolution

from .problem import MpcProblem, SolveResult

__all__ = ["solve_de", "DE_VIOLATION_PENALTY"]

DE_VIOLATION_PENALTY = 1e12  # per metre of violation


def solve_de(
    problem: MpcProblem,
    maxiter: int = 60,
    popsize: int = 15,
    seed: int = 0,
    time_budget_s: float | None = None,
    stop_flag: np.ndarray | None = None,
) -> SolveResult:
    """Minimise one step's cost by differential evolution.

    Parameters
    ----------
    problem : MpcProblem
    maxiter, popsize : int
        scipy's generations and population factor (population ``popsize * N``).
    seed : int
        Random seed; the same seed gives the same result.
    time_budget_s : float, optional
        Stop after the generation that passes this wall time from the call.
    stop_flag : ndarray of int64, shape (1,), optional
        Stop after the generation in which ``stop_flag[0]`` became non-zero.

    Returns
    -------
    SolveResult
        Never flagged optimal; ``nodes`` counts objective evaluations; ``stop_reason``
        says whether the budget or the flag cut the generations short.
    """
    deadline = np.inf if time_budget_s is None else time.perf_counter() + time_budget_s
    model = problem.model
    n, k = model.horizon_steps, model.level_count
    evaluations = [0]

    def merit(x):
        levels = np.clip(np.rint(np.atleast_2d(x.T)), 1, k).astype(np.int64)
        evaluations[0] += len(levels)
        cost, violation = problem.evaluate(levels)
        return cost + DE_VIOLATION_PENALTY * violation

    stopped: list[str | None] = [None]

    def should_stop(intermediate_result) -> bool:
        if stop_flag is not None and stop_flag[0]:
            stopped[0] = "cancelled"
        elif time.perf_counter() >= deadline:
            stopped[0] = "time_budget"
        return stopped[0] is not None

    found = differential_evolution(
        merit,
        bounds=[(1, k)] * n,
        integrality=np.ones(n, dtype=bool),
        maxiter=maxiter,
        popsize=popsize,
        seed=seed,
        polish=False,
        vectorized=True,
        updating="deferred",
        tol=0.0,
        callback=should_stop,
    )
    levels = np.clip(np.rint(found.x), 1, k).astype(np.int64)
    cost, violation = problem.evaluate(levels)
    return SolveResult(
        levels,
        float(cost[0]),
        float(violation[0]),
        False,
        float("nan"),
        evaluations[0],
        bool(violation[0] > 0),
        "de",
        stopped[0],
    )
