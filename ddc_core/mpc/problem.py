"""One step's MPC integer problem: build it, evaluate any batch of sequences, solve it.

Levels are 1-based throughout this public API (as the controller returns them).

Cost of a sequence ``k_1..k_N`` from state ``s_0``, previous level ``k_0``, position
``x_0`` (eq. 5-6, 12-17), with ``s_n = A s_{n-1} + B F(k_n)``, ``e_n = x_ref,n - x_n``:

* energy ``E = sum_n S(x_0)[k_{n-1}, k_n] + kt T_s abs(v_n)^3`` in J (eq. 15-17);
* tracking ``T = sum_n W2 e_n^2 + (v_ref,n - v_n)^2`` (eq. 14, Q = diag(W2, 1));
* MPC1: ``J1 = (W1 E + T) / T_H``; MPC2: ``J2 = E / T_H`` with ``abs(e_n) <= delta``,
  violation ``V = max_n max(0, abs(e_n) - delta)``. The MPC2 optimum is the least V
  first (feasible when 0), then the least J2 among the sequences whose V is within
  ``VIOLATION_TIE_M`` of that least.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .clock import now_s
from .exact import (
    BAD_WARM_START,
    MODE_ENERGY,
    MODE_TRACKING,
    STOP_REASONS,
    VIOLATION_TIE_M,
    solve_kernel,
)
from .model import MpcModel

__all__ = ["MpcProblem", "SolveResult", "VIOLATION_TIE_M"]

_NO_NODE_BUDGET = 2**62
# The stop flag of solves that are given none; only ever read.
_NEVER_STOP = np.zeros(1, dtype=np.int64)


@dataclass(slots=True)
class SolveResult:
    """What a solver found for one step (a plain record: slots, not frozen, so that
    building one costs a fraction of a microsecond in the controller's loop).

    Attributes
    ----------
    levels : ndarray of int, shape (N,)
        The sequence, 1-based.
    cost : float
        Its objective (J1, or J2), by the solver's own arithmetic; equal to what
        :meth:`MpcProblem.evaluate` gives to rounding (1e-12 relative).
    violation_m : float
        Its largest band violation (MPC2; 0 for MPC1).
    optimal : bool
        True when proven optimal (gap 0); False when a budget or a stop request ended
        the search early.
    lower_bound : float
        A proven lower bound on the optimal cost (equal to ``cost`` when optimal; for
        DE, nan).
    nodes : int
        Nodes visited (exact) or objective evaluations (DE).
    infeasible : bool
        MPC2: the sequence violates the band (for the exact solver and brute force:
        proven that no sequence meets it; an exact search a budget stopped before it
        found an in-band sequence leaves it False, with ``violation_m`` > 0).
    solver : str
    stop_reason : str or None
        Why the search ended early: ``"node_budget"``, ``"time_budget"`` or
        ``"cancelled"``; None when it ran to the end (proven, or DE's generations).
    """

    levels: np.ndarray
    cost: float
    violation_m: float
    optimal: bool
    lower_bound: float
    nodes: int
    infeasible: bool
    solver: str
    stop_reason: str | None = None

    @property
    def gap(self) -> float:
        """Relative optimality gap ``(cost - lower_bound) / abs(cost)``; 0 when proven."""
        if self.optimal:
            return 0.0
        return float((self.cost - self.lower_bound) / max(abs(self.cost), 1e-300))


class MpcProblem:
    """The integer problem of one MPC step.

    Parameters
    ----------
    model : MpcModel
        Prediction model and weights of the controller.
    x_m, v_m_s : float
        Present position and velocity.
    previous_level : int
        The level applied now (1-based); the first shift is from it.
    x_ref_m, v_ref_m_s : array_like, shape (N,)
        Reference positions and velocities at ``t + n T_s``, n = 1..N.
    """

    def __init__(
        self, model: MpcModel, x_m: float, v_m_s: float, previous_level: int, x_ref_m, v_ref_m_s
    ):
        n, levels = model.horizon_steps, model.level_count
        if not 1 <= int(previous_level) <= levels:
            raise ValueError(f"previous_level: must be 1..{levels}, got {previous_level}")
        self.model = model
        self.state = np.array([float(x_m), float(v_m_s)])
        self.previous_level = int(previous_level)
        self.x_ref_m = np.ascontiguousarray(x_ref_m, dtype=float)
        self.v_ref_m_s = np.ascontiguousarray(v_ref_m_s, dtype=float)
        for name, arr in (("x_ref_m", self.x_ref_m), ("v_ref_m_s", self.v_ref_m_s)):
            if arr.shape != (n,):
                raise ValueError(f"{name}: needs shape ({n},) for N = {n}, got {arr.shape}")
        self.shift_table_j = model.shift_table(float(x_m))

    @classmethod
    def from_reference(
        cls, model: MpcModel, t_s: float, x_m: float, v_m_s: float, previous_level: int, reference
    ) -> MpcProblem:
        """Build with the preview ``reference.sample(t_s + n T_s)``, n = 1..N."""
        times = t_s + model.sample_time_s * np.arange(1, model.horizon_steps + 1)
        x_ref, v_ref = reference.sample(times)
        return cls(model, x_m, v_m_s, previous_level, x_ref, v_ref)

    @property
    def horizon_steps(self) -> int:
        """N."""
        return self.model.horizon_steps

    def parameters(self) -> np.ndarray:
        """(energy weight, throttle weight, tracking weight, W2, delta) for the kernels."""
        m = self.model
        return np.array(
            [
                m.energy_weight,
                m.energy_weight * m.throttle_coefficient * m.sample_time_s,
                m.tracking_weight,
                m.w2,
                m.delta_m,
            ]
        )

    def evaluate(self, levels) -> tuple[np.ndarray, np.ndarray]:
        """Cost and band violation of a batch of sequences, vectorised.

        Parameters
        ----------
        levels : array_like of int, shape (S, N) or (N,)
            1-based level sequences.

        Returns
        -------
        cost : ndarray, shape (S,)
            J1 (MPC1) or J2 (MPC2; computed whether or not the band is met).
        violation_m : ndarray, shape (S,)
            ``max_n max(0, abs(e_n) - delta)``; zeros for MPC1.
        """
        m = self.model
        seqs = np.atleast_2d(np.asarray(levels))
        n = m.horizon_steps
        if seqs.shape[1] != n:
            raise ValueError(f"levels: needs {n} columns (N), got {seqs.shape[1]}")
        if seqs.size and (seqs.min() < 1 or seqs.max() > m.level_count):
            raise ValueError(f"levels: must be 1..{m.level_count}")
        idx = seqs.astype(np.int64) - 1
        sums = _Sums(len(idx), self.state)
        previous = np.full(len(idx), self.previous_level - 1)
        for step in range(n):
            sums.add_stage(self, step, previous, idx[:, step])
            previous = idx[:, step]
        return sums.cost_and_violation(m)

    def brute_force(self, chunk: int = 1 << 20) -> SolveResult:
        """The optimum by evaluating all K^N sequences (small N only).

        Sequences sharing their first levels share those stages: for each prefix of the
        first N - R levels (R the most with K^R <= ``chunk``), the last R stages are
        expanded level by level, K children per partial sequence, with the stage
        arithmetic of :meth:`evaluate` (so each sequence gets the same cost and
        violation, in about K / (K - 1) stage evaluations instead of N).
        """
        m = self.model
        k, n = m.level_count, m.horizon_steps
        total = k**n
        if total > 5e7:
            raise ValueError(f"brute_force: K^N = {total} sequences is too many (max 5e7)")
        tail = max((r for r in range(n + 1) if k**r <= chunk), default=0)
        best_viol, best_cost, best = np.inf, np.inf, None
        for prefix in itertools.product(range(k), repeat=n - tail):
            sums = _Sums(1, self.state)
            previous = np.array([self.previous_level - 1])
            for step in range(n):
                if step < n - tail:
                    level = np.array([prefix[step]])
                else:  # every partial sequence gets each of the K levels next
                    sums.repeat(k)
                    previous = np.repeat(previous, k)
                    level = np.tile(np.arange(k), len(previous) // k)
                sums.add_stage(self, step, previous, level)
                previous = level
            cost, viol = sums.cost_and_violation(m)
            tied = viol <= viol.min() + VIOLATION_TIE_M
            i = int(np.flatnonzero(tied)[np.argmin(cost[tied])])
            if viol[i] < best_viol - VIOLATION_TIE_M or (
                viol[i] <= best_viol + VIOLATION_TIE_M and cost[i] < best_cost
            ):
                digits = [i // k**r % k for r in range(tail - 1, -1, -1)]
                best_viol, best_cost = float(viol[i]), float(cost[i])
                best = np.array([*prefix, *digits], dtype=np.int64) + 1
        assert best is not None
        return SolveResult(
            best, best_cost, best_viol, True, best_cost, total, best_viol > 0, "brute_force"
        )

    def solve_exact(
        self,
        warm_start=None,
        node_budget: int | None = None,
        cost_to_go_bound: bool = True,
        time_budget_s: float | None = None,
        stop_flag: np.ndarray | None = None,
    ) -> SolveResult:
        """Global optimum by branch and bound (:mod:`ddc_core.mpc.exact`).

        Parameters
        ----------
        warm_start : array_like of int, shape (N,), optional
            First incumbent, 1-based; default: hold the previous level.
        node_budget : int, optional
            Stop after this many nodes; the result then says ``optimal=False`` and
            carries the proven ``lower_bound``.
        cost_to_go_bound : bool
            Use the cost-to-go bounds (off: partial costs only; for checks).
        time_budget_s : float, optional
            Wall time from this call after which the search stops (anytime mode: the
            best sequence so far and a proven lower bound; ``optimal=False`` unless it
            finished in time). Every loop of the kernel looks at the clock after at
            most ``CHECK_WORK`` stage evaluations (microseconds), and what follows the
            search is O(N).
        stop_flag : ndarray of int64, shape (1,), optional
            The search stops soon after another thread sets ``stop_flag[0]`` non-zero
            (microseconds).
        """
        t0 = now_s()  # the kernels' clock, so that they can test the deadline
        m = self.model
        n = m.horizon_steps
        if warm_start is None:
            warm = np.full(n, self.previous_level, dtype=np.int64)
        else:
            warm = np.asarray(warm_start, dtype=np.int64)
            if warm.shape != (n,):
                raise ValueError(
                    f"warm_start: needs {n} levels in 1..{m.level_count}, got shape {warm.shape}"
                )
        deadline = math.inf if time_budget_s is None else t0 + float(time_budget_s)
        levels, value, violation, nodes, lower, reason, infeasible = solve_kernel(
            MODE_TRACKING if m.kind == "mpc1" else MODE_ENERGY,
            self.state,
            self.previous_level - 1,
            self.x_ref_m,
            self.v_ref_m_s,
            m.forces_n,
            self.shift_table_j,
            self.parameters(),
            m.a,
            m.b,
            m.powers,
            m.reach,
            m.step_response,
            m.track_pwp,
            m.track_wp,
            m.track_w,
            warm,
            _NO_NODE_BUDGET if node_budget is None else node_budget,
            deadline,
            _NEVER_STOP if stop_flag is None else stop_flag,
            cost_to_go_bound,
        )
        if reason == BAD_WARM_START:
            raise ValueError(
                f"warm_start: needs {n} levels in 1..{m.level_count}, "
                f"got {warm.min()}..{warm.max()}"
            )
        return SolveResult(
            levels,
            value,
            violation,
            reason == 0,
            lower,
            nodes,
            infeasible,
            "exact",
            STOP_REASONS[reason],
        )

    def solve_de(
        self,
        maxiter: int = 60,
        popsize: int = 15,
        seed: int = 0,
        time_budget_s: float | None = None,
        stop_flag: np.ndarray | None = None,
    ) -> SolveResult:
        """Differential evolution with integrality, as the paper (see :mod:`.de`)."""
        from .de import solve_de

        return solve_de(
            self,
            maxiter=maxiter,
            popsize=popsize,
            seed=seed,
            time_budget_s=time_budget_s,
            stop_flag=stop_flag,
        )


class _Sums:
    """Running state and cost sums of a batch of partial sequences (one stage at a time)."""

    def __init__(self, size: int, state: np.ndarray):
        self.x = np.full(size, state[0])
        self.v = np.full(size, state[1])
        self.shift = np.zeros(size)
        self.throttle = np.zeros(size)
        self.tracking = np.zeros(size)
        self.violation = np.zeros(size)

    def repeat(self, k: int) -> None:
        """Each partial sequence ``k`` times over, for its ``k`` children."""
        for name, value in vars(self).items():
            setattr(self, name, np.repeat(value, k))

    def add_stage(
        self, problem: MpcProblem, step: int, previous: np.ndarray, level: np.ndarray
    ) -> None:
        """Apply 0-based ``level`` after ``previous`` at sample ``step``."""
        m = problem.model
        a, b, force = m.a, m.b, m.forces_n[level]
        self.shift = self.shift + problem.shift_table_j[previous, level]
        self.x, self.v = (
            a[0, 0] * self.x + a[0, 1] * self.v + b[0] * force,
            a[1, 0] * self.x + a[1, 1] * self.v + b[1] * force,
        )
        self.throttle = self.throttle + np.abs(self.v) ** 3
        e = problem.x_ref_m[step] - self.x
        self.tracking = self.tracking + (m.w2 * e**2 + (problem.v_ref_m_s[step] - self.v) ** 2)
        self.violation = np.maximum(self.violation, np.abs(e) - m.delta_m)

    def cost_and_violation(self, m: MpcModel) -> tuple[np.ndarray, np.ndarray]:
        """J1 or J2, and the band violation (zeros for MPC1)."""
        energy = self.shift + m.throttle_coefficient * m.sample_time_s * self.throttle
        cost = m.energy_weight * energy + m.tracking_weight * self.tracking
        if m.kind == "mpc1":
            return cost, np.zeros(len(cost))
        return cost, np.maximum(self.violation, 0.0)
