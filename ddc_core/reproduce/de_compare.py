"""How good is differential evolution for its time? A quality-against-time ladder.

One closed-loop run with the exact solver collects the MPC problem of every step. A
problem set stratified over the trajectory is drawn from them once (:func:`stratify`:
holds, moves, and transitions where the reference starts, stops or turns within the
horizon, evenly spaced in time within each stratum); every rung of :data:`DE_LADDER`
(generations x population factor) solves that same set by DE (through
:meth:`MpcProblem.solve_de` only) and is scored against the exact optimum: share of
problems at the optimum (overall and per stratum), the spread of the excess cost, band
violations, time.
"""

from __future__ import annotations

import time

import numpy as np

from ..config import SimulationConfig
from ..controllers.mpc import Mpc
from ..simulation import simulate

__all__ = [
    "DE_LADDER",
    "STRATA",
    "de_ladder",
    "collect_problems",
    "score_rung",
    "stratify",
    "stratum",
]

# (maxiter, popsize) of each rung; every rung scores the same problems. The paper's
# own budgets (seconds to minutes a step) are beyond the top rung: 21 problems at
# 800 x 60 or more would take longer than the whole reproduction may.
DE_LADDER = [(10, 5), (30, 10), (60, 15), (150, 25), (300, 40)]
STRATA = ("hold", "move", "transition")
PER_STRATUM = 7  # 21 problems a rung
OPTIMAL_REL = 1e-9
_STILL_M_S = 1e-9  # a reference slower than this holds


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


def stratum(problem) -> str:
    """``hold`` (the reference stands over the whole horizon), ``move`` (it moves one way
    throughout) or ``transition`` (it starts, stops or turns within the horizon)."""
    v = problem.v_ref_m_s
    moving = np.abs(v) > _STILL_M_S
    if not moving.any():
        return "hold"
    if moving.all() and (np.all(v > 0) or np.all(v < 0)):
        return "move"
    return "transition"


def stratify(problems: list[tuple], per_stratum: int = PER_STRATUM) -> list[int]:
    """Indices of up to ``per_stratum`` problems of each stratum, evenly spaced in time
    within it (the first and last included), in time order."""
    chosen: list[int] = []
    for name in STRATA:
        members = [i for i, p in enumerate(problems) if stratum(p[0]) == name]
        if len(members) <= per_stratum:
            chosen += members
        else:
            picks = np.linspace(0, len(members) - 1, per_stratum).round().astype(int)
            chosen += [members[k] for k in picks]
    return sorted(chosen)


def collect_problems(config: SimulationConfig, every: int) -> list[tuple]:
    """Run ``config`` (an exact MPC); (problem, exact cost, violation, time) per sample."""
    controller = _CollectingMpc(config.controller, every)
    simulate(config, controller=controller)
    return controller.problems


def score_rung(
    problems: list[tuple],
    maxiter: int,
    popsize: int,
    seed: int = 0,
    indices: list[int] | None = None,
) -> dict:
    """Solve ``problems`` by DE at one budget and score it against the exact optima.

    Returns
    -------
    dict
        ``optimum_share`` (DE within 1e-9 relative of the optimum, band no worse) and
        ``optimum_share_<stratum>``; ``excess_median``, ``excess_p75``, ``excess_p90``
        (relative, where DE met the band as well as exact); ``excess_max`` (in the
        objective's own units: a near-zero optimum makes relative maxima meaningless);
        ``band_violations`` (DE broke MPC2's band where the exact solver met it),
        ``exact_never_worse``, median times of both, and ``problem_ids`` (the indices
        scored, so that rungs can be checked to score the same problems).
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
    at_optimum = same_band & (np.abs(excess) <= OPTIMAL_REL)
    kinds = np.array([stratum(p[0]) for p in problems])

    def quantile(q: float) -> float | None:
        return float(np.quantile(excess[same_band], q)) if same_band.any() else None

    return {
        "maxiter": maxiter,
        "popsize": popsize,
        "problems": len(rows),
        "problem_ids": list(range(len(rows))) if indices is None else list(indices),
        "optimum_share": float(np.mean(at_optimum)),
        **{
            f"optimum_share_{name}": float(np.mean(at_optimum[kinds == name]))
            if (kinds == name).any()
            else None
            for name in STRATA
        },
        "excess_median": quantile(0.5),
        "excess_p75": quantile(0.75),
        "excess_p90": quantile(0.9),
        "excess_max": float((de - exact)[same_band].max()) if same_band.any() else None,
        "band_violations": int(band_worse.sum()),
        "exact_never_worse": bool(np.all(exact_better_band | (excess >= -1e-9))),
        "exact_time_median_s": float(np.median(a[:, 2])),
        "de_time_median_s": float(np.median(a[:, 5])),
    }


def de_ladder(
    config: SimulationConfig,
    per_stratum: int = PER_STRATUM,
    ladder: list[tuple[int, int]] = DE_LADDER,
) -> dict:
    """Collect ``config``'s problems, draw one stratified set and score every rung of
    ``ladder`` on that same set."""
    problems = collect_problems(config, 1)
    ids = stratify(problems, per_stratum)
    chosen = [problems[i] for i in ids]
    seed = getattr(config.controller, "seed", 0)
    rungs = [score_rung(chosen, maxiter, popsize, seed, ids) for maxiter, popsize in ladder]
    return {
        "controller": config.controller.kind,
        "horizon_steps": problems[0][0].horizon_steps if problems else 0,
        "problems_collected": len(problems),
        "strata": {name: sum(stratum(p[0]) == name for p in chosen) for name in STRATA},
        "rungs": rungs,
    }
