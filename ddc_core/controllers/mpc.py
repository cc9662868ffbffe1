"""MPC1 and MPC2 (eq. 5-17) as controllers of the simulation's step interface.

Each step builds the step's :class:`~ddc_core.mpc.MpcProblem` from the measured
position and velocity, the applied level and the reference preview, solves it (exactly
by branch and bound, or by differential evolution as the paper did) and applies the
first level. The prediction uses the load model alone, whatever the plant; the one-step
prediction error against the next measurement is reported in :meth:`Mpc.stats`.

With ``time_budget_s`` set, every step (problem build, solve, bookkeeping) is meant to
end within that wall time: the solver gets the time left minus a reserve
(:meth:`Mpc.budget_reserve_s`) and returns its best sequence with a proven lower bound.
What follows its deadline is bounded: every loop of the kernel looks at the clock after
at most ``CHECK_WORK`` stage evaluations (microseconds), it returns in O(N), and the
step's bookkeeping takes tens of microseconds, far inside the reserve. Python's garbage
collector is held off during a budgeted step (a collection it would start there runs at
the next allocation after the step: a full collection can take longer than a whole budget).
A step can still overrun when the operating system runs other work on its core:
:meth:`Mpc.stats` counts the overruns and, apart, those whose own CPU time stayed within
the budget (the thread was waiting).
:meth:`Mpc.cancel` (callable from any thread) stops a solve in progress within
microseconds and every later one at once.
"""

from __future__ import annotations

import gc
import heapq
import math
import time

import numpy as np

from ..config import Mpc1Config, Mpc2Config
from ..mpc import MpcModel, MpcProblem, SolveResult
from ..plants import PlantState
from .base import ControlSetup, Reference

__all__ = ["Mpc", "BUDGET_RESERVE", "BUDGET_RESERVE_MAX_S"]

# Share of the time budget kept back for what follows the solver's deadline, at most
# BUDGET_RESERVE_MAX_S: it covers the stop latency (every loop of the kernel looks at the
# clock after at most CHECK_WORK stage evaluations) and the step's bookkeeping. Whether it
# is enough shows as budget overruns in `ddc bench --cold` (benchmarks/solver.py --cold).
BUDGET_RESERVE = 0.05
BUDGET_RESERVE_MAX_S = 1e-3


class Mpc:
    """MPC1 or MPC2 as a :class:`~ddc_core.controllers.base.Controller`.

    Parameters
    ----------
    config : Mpc1Config or Mpc2Config
        T_s, T_H, weights (W1, W2) or bound (delta), solver and its options.
    """

    def __init__(self, config: Mpc1Config | Mpc2Config):
        self.config = config
        self.sample_time_s = config.sample_time_s
        self.model: MpcModel | None = None
        self._stop = np.zeros(1, dtype=np.int64)  # read by the solver kernel, nogil

    def reset(self, setup: ControlSetup) -> None:
        """Build the prediction model for ``setup``'s system and levels; clear the counters."""
        self.model = MpcModel(setup.system, self.config, setup.levels)
        self._plan: np.ndarray | None = None
        self._predicted: np.ndarray | None = None
        self.last_problem: MpcProblem | None = None
        self.last_result: SolveResult | None = None
        # Per-step solve times and nodes (solve_times_s, nodes_per_step); everything
        # stats() reports is kept as a running aggregate, so that it costs O(1).
        self._solve_times: list[float] = []
        self._nodes: list[int] = []
        self._solve_median = _RunningMedian()
        self._solve_time_max = 0.0
        self._nodes_total = 0
        self._nodes_max = 0
        self._infeasible = 0
        self._band_unreached = 0
        self._unproven = 0
        self._worst_gap = 0.0
        self._step_time_max: float | None = None
        self._overruns = 0
        self._overruns_descheduled = 0
        self._prediction_n = 0
        self._prediction_sum_sq = 0.0
        self._prediction_max = 0.0
        self._stop[0] = 0
        if self.config.solver == "exact":  # load the compiled kernel before the first step
            n = self.model.horizon_steps
            MpcProblem(self.model, 0.0, 0.0, 1, np.zeros(n), np.zeros(n)).solve_exact(node_budget=1)

    def update(self, **params) -> None:
        """Change W1, W2 (MPC1) or delta_m (MPC2) live, from the next step on.

        Raises
        ------
        ValueError
            For an unknown name or a value outside the config's allowed range.
        """
        allowed = sorted(self.config.live_fields)
        unknown = sorted(set(params) - set(allowed))
        if unknown:
            raise ValueError(
                f"{', '.join(unknown)}: not live-tunable for {self.config.kind} "
                f"(allowed: {', '.join(allowed)}; T_s or T_H need a new Mpc)"
            )
        model_cls = Mpc1Config if self.config.kind == "mpc1" else Mpc2Config
        self.config = model_cls.model_validate({**self.config.model_dump(), **params})
        if self.model is not None:
            self.model.set_weights(**params)

    def cancel(self) -> None:
        """Stop the solve in progress and make every later step return at once.

        Safe to call from any thread (it sets a flag that every loop of the solver reads
        after at most ``CHECK_WORK`` stage evaluations; DE reads it once per generation).
        The steps then apply the best sequence found so far (the shifted previous plan at
        worst), so the run ends as soon as its own ``should_stop`` is polled.
        :meth:`reset` clears it.
        """
        self._stop[0] = 1

    @property
    def cancelled(self) -> bool:
        """True after :meth:`cancel`, until the next :meth:`reset`."""
        return bool(self._stop[0])

    def step(self, t_s: float, state: PlantState, reference: Reference) -> int:
        """Solve this step's problem and return the first level of the optimum.

        With a time budget, the garbage collector is held off until the step is done.
        """
        if self.config.time_budget_s is None or not gc.isenabled():
            return self._step(t_s, state, reference)
        gc.disable()
        try:
            return self._step(t_s, state, reference)
        finally:
            gc.enable()

    def _step(self, t_s: float, state: PlantState, reference: Reference) -> int:
        start = time.perf_counter()
        timed = self.config.time_budget_s is not None
        cpu_start = time.thread_time() if timed else 0.0
        model = self.model
        if model is None:
            raise RuntimeError("Mpc.step: call reset() first")
        if self._predicted is not None:
            error = abs(state.x_m - self._predicted[0])
            self._prediction_n += 1
            self._prediction_sum_sq += error * error
            self._prediction_max = max(self._prediction_max, error)
        problem = MpcProblem.from_reference(
            model, t_s, state.x_m, state.v_m_s, state.level, reference
        )
        t0 = time.perf_counter()
        result = self._solve(problem, start)
        solve_time = time.perf_counter() - t0
        self._solve_times.append(solve_time)
        self._solve_median.add(solve_time)
        self._solve_time_max = max(self._solve_time_max, solve_time)
        self.last_problem = problem
        self._record(result)
        first = int(result.levels[0])
        self._plan = result.levels
        f = model.forces_n[first - 1]
        self._predicted = model.a @ problem.state + model.b * f
        step_time = time.perf_counter() - start
        self._step_time_max = max(self._step_time_max or 0.0, step_time)
        budget = self.config.time_budget_s
        if budget and step_time > budget:
            self._overruns += 1
            self._overruns_descheduled += time.thread_time() - cpu_start <= budget
        return first

    def budget_reserve_s(self) -> float:
        """Wall time kept back from each step's budget for what follows the solver."""
        budget = self.config.time_budget_s
        return 0.0 if budget is None else min(BUDGET_RESERVE * budget, BUDGET_RESERVE_MAX_S)

    def _solve(self, problem: MpcProblem, step_start_s: float) -> SolveResult:
        c = self.config
        time_left = None
        if c.time_budget_s is not None:
            time_left = max(
                step_start_s + c.time_budget_s - self.budget_reserve_s() - time.perf_counter(), 0.0
            )
        if c.solver == "de":
            return problem.solve_de(
                c.de_maxiter,
                c.de_popsize,
                c.seed + len(self._nodes),
                time_budget_s=time_left,
                stop_flag=self._stop,
            )
        warm = None
        if self._plan is not None:
            warm = np.concatenate([self._plan[1:], self._plan[-1:]])
        return problem.solve_exact(
            warm, c.node_budget, time_budget_s=time_left, stop_flag=self._stop
        )

    def _record(self, result: SolveResult) -> None:
        self.last_result = result
        self._nodes.append(result.nodes)
        self._nodes_total += int(result.nodes)
        self._nodes_max = max(self._nodes_max, int(result.nodes))
        self._infeasible += result.infeasible
        self._band_unreached += result.violation_m > 0 and not result.infeasible
        if result.solver == "exact" and not result.optimal:
            self._unproven += 1
            self._worst_gap = max(self._worst_gap, result.gap)

    @property
    def solve_times_s(self) -> np.ndarray:
        """Wall time of every step's solve so far."""
        return np.asarray(self._solve_times)

    @property
    def nodes_per_step(self) -> np.ndarray:
        """Nodes visited (exact) or evaluations (DE) of every step so far."""
        return np.asarray(self._nodes)

    def stats(self) -> dict:
        """Solver counters of the run (goes into ``Metrics.controller``).

        ``infeasible_steps``: MPC2 steps where no sequence met the band (with DE: where
        DE's sequence did not). ``band_unreached_steps``: exact MPC2 steps a budget
        stopped before an in-band sequence was found (the band may be met; not counted
        infeasible).
        ``unproven_steps``/``worst_gap``: exact steps a node or time budget (or a
        cancel) stopped early, and the largest relative gap (cost - lower bound) / cost
        among them; ``proven_optimal_share`` = 1 - unproven / steps (exact solver).
        ``time_budget_s``, ``step_time_max_s`` (whole step, wall) and
        ``budget_overruns``: steps longer than the budget (0 without one);
        ``budget_overruns_descheduled``: those of them whose own CPU time
        (``time.thread_time``) stayed within the budget, i.e. the thread waited for its
        core.
        ``prediction_error_*``: next measured position minus the model's one-step
        prediction (the load model against the plant actually run).

        Every figure is a running aggregate kept step by step (the median by two
        heaps), so a call costs the same however long the run has been.
        """
        steps = len(self._solve_times)
        budget = self.config.time_budget_s
        exact = self.config.solver == "exact" and steps
        n_pred = self._prediction_n
        return {
            "kind": self.config.kind,
            "solver": self.config.solver,
            "horizon_steps": self.model.horizon_steps if self.model else 0,
            "steps": steps,
            "nodes_total": self._nodes_total,
            "nodes_max": self._nodes_max,
            "solve_time_median_s": self._solve_median.value,
            "solve_time_max_s": self._solve_time_max if steps else None,
            "infeasible_steps": int(self._infeasible),
            "band_unreached_steps": int(self._band_unreached),
            "unproven_steps": int(self._unproven),
            "worst_gap": float(self._worst_gap),
            "proven_optimal_share": 1.0 - self._unproven / steps if exact else None,
            "time_budget_s": budget,
            "step_time_max_s": self._step_time_max,
            "budget_overruns": self._overruns,
            "budget_overruns_descheduled": self._overruns_descheduled if budget else 0,
            "cancelled": self.cancelled,
            "prediction_error_rms_m": math.sqrt(self._prediction_sum_sq / n_pred)
            if n_pred
            else 0.0,
            "prediction_error_max_m": self._prediction_max,
        }


class _RunningMedian:
    """The exact median of the values added so far, as ``np.median`` gives it: two
    heaps hold the lower and the upper half (O(log n) to add, O(1) to read)."""

    def __init__(self) -> None:
        self._low: list[float] = []  # negated: a max-heap of the lower half
        self._high: list[float] = []

    def add(self, value: float) -> None:
        """Take one more value."""
        if self._low and value > -self._low[0]:
            heapq.heappush(self._high, value)
        else:
            heapq.heappush(self._low, -value)
        if len(self._low) > len(self._high) + 1:
            heapq.heappush(self._high, -heapq.heappop(self._low))
        elif len(self._high) > len(self._low):
            heapq.heappush(self._low, -heapq.heappop(self._high))

    @property
    def value(self) -> float | None:
        """The median, None before the first value."""
        if not self._low:
            return None
        if len(self._low) > len(self._high):
            return -self._low[0]
        return (-self._low[0] + self._high[0]) / 2.0
