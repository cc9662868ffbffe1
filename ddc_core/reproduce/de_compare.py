"""How far from optimal was the paper's DE? Both solvers on the same closed-loop steps."""

from __future__ import annotations

import time

import numpy as np

from ..config import SimulationConfig
from ..controllers.mpc import Mpc
from ..simulation import simulate

__all__ = ["compare_de_on_run"]


class _ComparingMpc:
    """An exact MPC that, every ``every`` steps, also solves the same problem by DE."""

    def __init__(self, config, every: int):
        self.inner = Mpc(config)
        self.sample_time_s = self.inner.sample_time_s
        self.every = every
        self.samples: list[dict] = []

    def reset(self, plant) -> None:
        self.inner.reset(plant)
        self.count = 0

    def step(self, t_s, state, reference) -> int:
        level = self.inner.step(t_s, state, reference)
        if self.count % self.every == 0:
            c = self.inner.config
            t0 = time.perf_counter()
            de = self.inner.last_problem.solve_de(c.de_maxiter, c.de_popsize,
                                                  c.seed + self.count)
            exact = self.inner.last_result
            self.samples.append({
                "t_s": t_s, "exact_cost": exact.cost, "de_cost": de.cost,
                "exact_violation_m": exact.violation_m, "de_violation_m": de.violation_m,
                "exact_time_s": float(self.inner.solve_times_s[-1]),
                "de_time_s": time.perf_counter() - t0, "exact_optimal": bool(exact.optimal)})
        self.count += 1
        return level

    def stats(self) -> dict:
        return self.inner.stats()


def compare_de_on_run(config: SimulationConfig, every: int) -> dict:
    """Run ``config`` (an exact MPC) and solve every ``every``-th step by DE as well.

    Returns
    -------
    dict
        ``samples`` (per step: both costs, violations, times) and a summary: share of
        steps where DE found the optimum (1e-9 relative), DE's median relative excess
        cost and its largest excess in the objective's own units (a near-zero optimum
        makes relative maxima meaningless), steps where DE broke MPC2's band although
        the exact solver met it, and the median times of both solvers.
    """
    controller = _ComparingMpc(config.controller, every)
    simulate(config, controller=controller)
    s = controller.samples
    band_worse = np.array([x["de_violation_m"] > x["exact_violation_m"] + 1e-12 for x in s],
                          dtype=bool)
    exact = np.array([x["exact_cost"] for x in s])
    de = np.array([x["de_cost"] for x in s])
    excess = (de - exact) / np.maximum(np.abs(exact), 1e-300)
    same_band = excess[~band_worse]
    exact_better_band = np.array([x["exact_violation_m"] < x["de_violation_m"] - 1e-12
                                  for x in s], dtype=bool)
    return {
        "controller": config.controller.kind, "steps_compared": len(s),
        "de_found_optimum_share": float(np.mean(~band_worse & (np.abs(excess) <= 1e-9))),
        "de_excess_median": float(np.median(same_band)) if same_band.size else None,
        "de_excess_abs_max": float((de - exact)[~band_worse].max()) if same_band.size else None,
        "de_band_violations": int(band_worse.sum()),
        "exact_never_worse": bool(np.all(exact_better_band | (excess >= -1e-9))),
        "exact_time_median_s": float(np.median([x["exact_time_s"] for x in s])),
        "de_time_median_s": float(np.median([x["de_time_s"] for x in s])),
        "samples": s,
    }
