"""``ddc calibrate``: fit chosen config fields to measured metrics by log least squares.

A target is one run (a base config with some fields overridden, e.g. the controller and
its weight) and the metrics measured on it (e.g. ``p_used_kw`` and ``n_shift`` from a
test rig, or the paper's Table 3). The fitted fields (e.g. ``system.dead_volume_m3``)
are searched within bounds on a log scale; the residual of a metric is
``log(ours / target)``, so every metric weighs by its relative error whatever its unit,
times the square root of its weight (default 1). The metrics of a discrete drive are
piecewise constant in small parameter changes (a shift more or less), so gradient
methods stall on the steps; the solver is Nelder-Mead (``scipy.optimize.minimize``,
derivative-free) in the unit log box, from a simplex of :data:`SIMPLEX_STEP` of each
log range. It converges when the simplex is within :data:`TOLERANCE` of the unit range
and its costs within :data:`TOLERANCE` of each other, and says "not converged" when the
evaluation budget ends it first. A forward-difference Jacobian at the fit (steps of
:data:`DIFF_STEP`) gives the correlation of the fitted parameters: a pair near +-1 acts
only together (the data cannot tell them apart).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .config import SimulationConfig
from .sweeps import apply_overrides

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "FitParameter",
    "CalibrationTarget",
    "CalibrationResult",
    "calibrate",
    "DIFF_STEP",
    "TOLERANCE",
    "leave_one_group_out",
]

DIFF_STEP = 0.05  # finite-difference step, as a share of each parameter's log range
SIMPLEX_STEP = 0.15  # the first simplex's edge, as a share of each log range
TOLERANCE = 2e-3  # simplex size (unit log range) and cost spread to stop at
_FLOOR = 1e-9  # metrics are floored here before the log (a zero count, say)
EvaluateMany = Callable[[list[SimulationConfig]], list[dict]]


@dataclass(frozen=True)
class FitParameter:
    """A config field to fit, within ``[low, high]`` (both > 0, searched in log)."""

    path: str
    low: float
    high: float

    def __post_init__(self):
        if not (0 < self.low < self.high and math.isfinite(self.high)):
            raise ValueError(
                f"{self.path}: bounds need 0 < low < high, got {self.low:g}:{self.high:g}"
            )

    def value(self, u: float) -> float:
        """The value at ``u`` in [0, 1] of the log range."""
        return float(math.exp(math.log(self.low) + u * math.log(self.high / self.low)))

    def position(self, value: float) -> float:
        """``u`` of ``value``, clamped into [0, 1]."""
        u = math.log(value / self.low) / math.log(self.high / self.low) if value > 0 else 0.0
        return min(1.0, max(0.0, u))


@dataclass
class CalibrationTarget:
    """One run (``overrides`` over the base config) and its measured ``metrics``."""

    overrides: dict[str, Any]
    metrics: dict[str, float]


@dataclass
class CalibrationResult:
    """Fitted values, the cost (half the sum of squared log residuals) before and
    after, and every target's metrics at the start and at the fit."""

    values: dict[str, float]
    start: dict[str, float]
    cost_start: float
    cost: float
    evaluations: int
    runs: int
    message: str
    rows: list[dict] = field(default_factory=list)
    converged: bool = False
    weights: dict[str, float] = field(default_factory=dict)
    correlation: list[list[float]] = field(default_factory=list)


class _Budget(Exception):
    """Raised inside the residual when the evaluation budget is spent."""


def calibrate(
    base: SimulationConfig,
    parameters: Sequence[FitParameter],
    targets: Sequence[CalibrationTarget],
    evaluate_many: EvaluateMany,
    max_evaluations: int = 30,
    progress: Callable[[int, float], None] | None = None,
    weights: dict[str, float] | None = None,
    start_values: dict[str, float] | None = None,
) -> CalibrationResult:
    """Fit ``parameters`` so that the targets' runs reproduce their metrics.

    Parameters
    ----------
    base : SimulationConfig
        The config every target overrides; also gives the starting values (clamped
        into the bounds).
    parameters : sequence of FitParameter
    targets : sequence of CalibrationTarget
    evaluate_many : callable
        Runs a list of configs and returns their summaries in order (e.g. ``run_many``
        on a pool); one call per evaluation, all targets at once.
    max_evaluations : int
        Budget of evaluations (each runs every target once), finite differences
        included; the best point so far is returned when it is spent.
    progress : callable, optional
        ``progress(evaluations, best_cost)`` after each evaluation.
    weights : dict, optional
        Metric name to its weight in the cost (default 1 each; 0 leaves it out).
    start_values : dict, optional
        Start here instead of at the base config's values (clamped into the bounds).
    """
    if not parameters:
        raise ValueError("--fit: give at least one parameter")
    weights = dict(weights or {})
    for metric, w in weights.items():
        if not (math.isfinite(w) and w >= 0):
            raise ValueError(f"--weight {metric}: must be a number >= 0, got {w}")
    start_data = base.model_dump(mode="json")
    for p in parameters:  # also checks each path exists
        apply_overrides(base, {p.path: p.value(0.5)})
    start = {p.path: _lookup(start_data, p.path) for p in parameters} | (start_values or {})
    import numpy as np  # here, so that the ddc parser stays free of numpy and scipy
    from scipy.optimize import minimize

    u0 = np.array([p.position(float(start[p.path])) for p in parameters])
    cache: dict[tuple, tuple[np.ndarray, list[dict]]] = {}
    best: dict[str, Any] = {"cost": math.inf, "u": u0}

    def run(u: np.ndarray, extra: bool = False) -> tuple[np.ndarray, list[dict]]:
        key = tuple(np.round(u, 12))
        if key in cache:
            return cache[key]
        if len(cache) >= max_evaluations + (len(parameters) if extra else 0):
            raise _Budget
        fitted = {p.path: p.value(float(x)) for p, x in zip(parameters, u, strict=True)}
        configs = [apply_overrides(base, t.overrides | fitted) for t in targets]
        summaries = evaluate_many(configs)
        measured = [s["metrics"] for s in summaries]
        residual = np.array(
            [
                math.sqrt(weights.get(k, 1.0)) * math.log(max(float(m[k]), _FLOOR) / max(v, _FLOOR))
                for t, m in zip(targets, measured, strict=True)
                for k, v in t.metrics.items()
            ]
        )
        cache[key] = (residual, measured)
        cost = 0.5 * float(residual @ residual)
        if cost < best["cost"]:
            best.update(cost=cost, u=u.copy())
        if progress is not None:
            progress(len(cache), best["cost"])
        return cache[key]

    cost_start = 0.5 * float(run(u0)[0] @ run(u0)[0])
    converged = False
    simplex = [u0] + [
        np.clip(u0 + np.where(np.arange(len(u0)) == i, _inward(u0[i]), 0.0), 0.0, 1.0)
        for i in range(len(u0))
    ]
    try:
        found = minimize(
            lambda u: 0.5 * float(run(np.clip(u, 0.0, 1.0))[0] @ run(np.clip(u, 0.0, 1.0))[0]),
            u0,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * len(u0),
            options={
                "xatol": TOLERANCE,
                "fatol": TOLERANCE,
                "maxfev": max_evaluations,
                "initial_simplex": np.array(simplex),
            },
        )
        converged = bool(found.success)
        message = ("converged: " if converged else "not converged: ") + str(found.message)
    except _Budget:
        message = f"not converged: stopped after the budget of {max_evaluations} evaluations"
    u_best = best["u"]
    evaluations = len(cache)  # the correlation's own evaluations are not the fit's
    correlation = _correlation(lambda u: run(u, extra=True)[0], u_best).tolist()
    values = {p.path: p.value(float(x)) for p, x in zip(parameters, u_best, strict=True)}
    measured_start, measured_fit = run(u0)[1], run(u_best)[1]
    rows = [
        {
            "overrides": t.overrides,
            "target": t.metrics,
            "start": {k: measured_start[i][k] for k in t.metrics},
            "fitted": {k: measured_fit[i][k] for k in t.metrics},
        }
        for i, t in enumerate(targets)
    ]
    return CalibrationResult(
        values,
        start,
        cost_start,
        best["cost"],
        evaluations,
        len(cache) * len(targets),
        message,
        rows,
        converged,
        {k: weights.get(k, 1.0) for t in targets for k in t.metrics},
        correlation,
    )


def _inward(u: float) -> float:
    """A simplex edge of :data:`SIMPLEX_STEP` from ``u``, pointing into [0, 1]."""
    return SIMPLEX_STEP if u + SIMPLEX_STEP <= 1.0 else -SIMPLEX_STEP


def _correlation(residual: Callable[[np.ndarray], np.ndarray], u: np.ndarray) -> np.ndarray:
    """Correlation of the fitted parameters from a forward-difference Jacobian at ``u``
    (steps of :data:`DIFF_STEP` inward from a bound); nan where it is singular."""
    import numpy as np

    r0 = residual(u)
    columns = []
    for i in range(len(u)):
        step = DIFF_STEP if u[i] + DIFF_STEP <= 1.0 else -DIFF_STEP
        moved = u.copy()
        moved[i] += step
        columns.append((residual(moved) - r0) / step)
    jac = np.column_stack(columns)
    try:
        cov = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full((len(u), len(u)), np.nan)
    scale = np.sqrt(np.abs(np.diag(cov)))
    return cov / np.outer(scale, scale)


def leave_one_group_out(
    base: SimulationConfig,
    parameters: Sequence[FitParameter],
    targets: Sequence[CalibrationTarget],
    group: Callable[[CalibrationTarget], str],
    evaluate_many: EvaluateMany,
    max_evaluations: int = 20,
    weights: dict[str, float] | None = None,
    start_values: dict[str, float] | None = None,
) -> list[dict]:
    """Fit on every group but one and predict the one left out, for each group.

    Returns, per group: its name, the fitted values, whether the fit converged, the
    in-sample cost per target row of the fit and the held-out cost per row of the
    group left out (half the sum of its weighted squared log residuals), and the
    held-out rows (ours / target).
    """
    names = sorted({group(t) for t in targets})
    folds = []
    for name in names:
        kept = [t for t in targets if group(t) != name]
        held = [t for t in targets if group(t) == name]
        fit = calibrate(
            base,
            parameters,
            kept,
            evaluate_many,
            max_evaluations,
            weights=weights,
            start_values=start_values,
        )
        predicted = calibrate(
            base, parameters, held, evaluate_many, 1, weights=weights, start_values=fit.values
        )
        folds.append(
            {
                "left_out": name,
                "values": fit.values,
                "converged": fit.converged,
                "in_sample_cost_per_row": fit.cost / len(kept),
                "held_out_cost_per_row": predicted.cost_start / len(held),
                "held_out_rows": predicted.rows,
            }
        )
    return folds


def _lookup(data: dict, path: str) -> Any:
    node: Any = data
    for part in path.split("."):
        node = node[part]
    return node
