"""How good is differential evolution for its time? A quality-against-time ladder.

One closed-loop run with the exact solver collects the MPC problems of every
``every``-th step; each rung of :data:`DE_LADDER` (generations x population factor,
from 10 x 5 to 1500 x 80, the longer rungs on fewer problems) then solves the first
problems of that set by DE (through :meth:`MpcProblem.solve_de` only) and is scored
against the exact optimum: share of problems at the optimum, excess cost, band
violations, time.
"""

from __future__ import annotations

import time

import numpy as np

from ..config import SimulationConfig
from ..controllers.mpc import Mpc
from ..simulation import simulate

__all__ = ["DE_LADDER", "de_ladder", "collect_problems", "score_rung"]

# (maxiter, popsize, problems at most): the top rungs run fewer problems to keep the
# whole ladder inside the reproduction's time budget.
DE_LADDER = [
    (10, 5, 24),
    (30, 10, 24),
    (60, 15, 24),
    (150, 25, 24),
    (300, 40, 12),
    (800, 60, 4),
    (1500, 80, 2),
]
OPTIMAL_REL = 1e-9


class _CollectingMpc:
    """An exact MPC that keeps every ``every``-th step's problem and exact result."""

    def __init__(self, config, every: int):
        self.inner = Mpc(config)
        self.sample_time_s = self.inner.sample_time_s
        self.every = every
        self.problems: list = []

    def reset(self, setup) -> None:
        self.inner.reset(setup)
        self.count = 0

    def update(self, **fields) -> None:
        self.inner.update(**fields)

    def step(self, t_s, state, reference) -> int:
        level = self.inner.step(t_s, state, reference)
        if self.count % self.every == 0:
            r = self.inner.last_result
            assert r is not None  # set by the step just taken
            self.problems.append(
                (
                    self.inner.last_problem,
                    r.cost,
                    r.violation_m,
                    float(self.inner.solve_times_s[-1]),
                )
            )
        self.count += 1
        return level

    def stats(self) -> dict:
        return self.inner.stats()


def collect_problems(config: SimulationConfig, every: int) -> list[tuple]:
    """Run ``config`` (an exact MPC); (problem, exact cost, violation, time) per sample."""
    controller = _CollectingMpc(config.controller, every)
    simulate(config, controller=controller)
    return controller.problems


def score_rung(problems: list[tuple], maxiter: int, popsize: int, seed: int = 0) -> dict:
    """Solve ``problems`` by DE at one budget and score it against the exact optima.

    Returns
    -------
    dict
        ``optimum_share`` (DE within 1e-9 relative of the optimum, band no worse),
        ``excess_median`` (relative, where DE met the band as well as exact),
        ``excess_max`` (in the objective's own units: a near-zero optimum makes
        relative maxima meaningless), ``band_violations`` (DE broke MPC2's band where
        the exact solver met it), ``exact_never_worse`` and median times of both.
    """
    rows = []
    for i, (problem, cost, violation, exact_time) in enumerate(problems):
        t0 = time.perf_counter()
        de = problem.solve_de(maxiter, popsize, seed + i)
        rows.append(
            (cost, violation, exact_time, de.cost, de.violation_m, time.perf_counter() - t0)
        )
    a = np.array(rows, dtype=float)
    exact, ex_violation, de, de_violation = a[:, 0], a[:, 1], a[:, 3], a[:, 4]
    band_worse = de_violation > ex_violation + 1e-12
    excess = (de - exact) / np.maximum(np.abs(exact), 1e-300)
    same_band = ~band_worse
    exact_better_band = ex_violation < de_violation - 1e-12
    return {
        "maxiter": maxiter,
        "popsize": popsize,
        "problems": len(rows),
        "optimum_share": float(np.mean(same_band & (np.abs(excess) <= OPTIMAL_REL))),
        "excess_median": float(np.median(excess[same_band])) if same_band.any() else None,
        "excess_max": float((de - exact)[same_band].max()) if same_band.any() else None,
        "band_violations": int(band_worse.sum()),
        "exact_never_worse": bool(np.all(exact_better_band | (excess >= -1e-9))),
        "exact_time_median_s": float(np.median(a[:, 2])),
        "de_time_median_s": float(np.median(a[:, 5])),
    }


def de_ladder(
    config: SimulationConfig, every: int, ladder: list[tuple[int, int, int]] = DE_LADDER
) -> dict:
    """Collect ``config``'s problems and score every rung of ``ladder`` on them."""
    problems = collect_problems(config, every)
    seed = getattr(config.controller, "seed", 0)
    rungs = [
        score_rung(problems[:count], maxiter, popsize, seed) for maxiter, popsize, count in ladder
    ]
    return {
        "controller": config.controller.kind,
        "horizon_steps": problems[0][0].horizon_steps if problems else 0,
        "problems_collected": len(problems),
        "rungs": rungs,
    }
