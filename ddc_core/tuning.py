"""Tune one controller parameter: the least-energy setting at a target error.

"At the target" means an e_mse in the band ``(1 - tolerance) * target .. target``: the
paper compares controllers "tuned to the same error", so a run far below the target is
not at it. Neither error nor energy is assumed monotone in the parameter (PID+FSA's
energy is not in W4, see docs/model.md). A scan over a grid finds the region; a
refinement then narrows in on the least-energy point in the band by midpoints towards its
neighbours and bisects the error's crossing of the target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from .config import SimulationConfig
from .sweeps import apply_overrides

__all__ = ["TuningResult", "tune_for_error", "scan_grid"]

Evaluate = Callable[[SimulationConfig], dict]


@dataclass
class TuningResult:
    """The tuned value, its run summary and every (value, e_mse, P_used, N_shift) tried.

    ``met`` is False when no value tried reached the band; ``value`` is then the
    least-energy one below the target, or, if none is, the one with the smallest error.
    """

    path: str
    value: float
    summary: dict
    target_e_mse_mm2: float
    met: bool
    history: list[tuple[float, float, float, int | None]] = field(default_factory=list)


def scan_grid(low: float, high: float, points: int, log_scale: bool) -> list[float]:
    """``points`` values from ``low`` to ``high``: geometric when ``log_scale`` (a zero
    ``low`` is kept as the first value, the rest geometric from ``high / 100``)."""
    if points < 2:
        raise ValueError(f"points: at least 2, got {points}")
    if not log_scale:
        return [low + (high - low) * i / (points - 1) for i in range(points)]
    first = low if low > 0 else high / 100
    count = points if low > 0 else points - 1
    values = [first * (high / first) ** (i / (count - 1)) for i in range(count)]
    return ([0.0] if low <= 0 else []) + values


def _between(a: float, b: float, log_scale: bool) -> float:
    return math.sqrt(a * b) if log_scale and a > 0 and b > 0 else 0.5 * (a + b)


def _closest_crossing(
    values: list[float], error: Callable[[float], float], target: float
) -> tuple[float, float] | None:
    """The neighbouring pair (one meeting the target, one not) whose feasible member
    comes closest to the target: bisecting it puts runs at the common error."""
    pairs = [
        (a, b)
        for a, b in zip(values, values[1:], strict=False)
        if (error(a) <= target) != (error(b) <= target)
    ]
    if not pairs:
        return None
    return max(pairs, key=lambda ab: max(e for e in map(error, ab) if e <= target))


def tune_for_error(
    base: SimulationConfig,
    path: str,
    target_e_mse_mm2: float,
    grid: Sequence[float],
    evaluate: Evaluate,
    refinements: int = 4,
    log_scale: bool = True,
    tolerance: float = 0.1,
) -> TuningResult:
    """The least-energy value of ``path`` whose run has e_mse in the target band.

    Parameters
    ----------
    base : SimulationConfig
        The run to tune.
    path : str
        Dotted field path, e.g. ``"controller.w4"``.
    target_e_mse_mm2 : float
        Largest allowed mean squared error.
    grid : sequence of float
        Scan values, ascending (see :func:`scan_grid`).
    evaluate : callable
        Runs one config and returns its summary (``{"metrics": {...}}``).
    refinements : int
        Rounds after the scan; each runs the midpoints between the least-energy
        feasible value so far and both its neighbours among the values run, and bisects
        the crossing of the target closest to it in error (so that some runs land at
        the common error even where energy is not monotone).
    log_scale : bool
        Midpoints geometric (for parameters spanning decades).
    tolerance : float
        Width of the band below the target, as a share of it (1.0 accepts any error up
        to the target).
    """
    if not 0.0 < tolerance <= 1.0:
        raise ValueError(f"tolerance: must be in (0, 1], got {tolerance}")
    summaries: dict[float, dict] = {}

    def run_summary(value: float) -> None:
        if value not in summaries:
            summaries[value] = evaluate(apply_overrides(base, {path: value}))

    def error(value: float) -> float:
        return summaries[value]["metrics"]["e_mse_mm2"]

    def power(value: float) -> float:
        return summaries[value]["metrics"]["p_used_kw"]

    def in_band(value: float) -> bool:
        return (1.0 - tolerance) * target_e_mse_mm2 <= error(value) <= target_e_mse_mm2

    for value in grid:
        run_summary(value)
    for _ in range(refinements):
        values = sorted(summaries)
        feasible = [v for v in values if error(v) <= target_e_mse_mm2]
        if not feasible:
            break
        best = min([v for v in feasible if in_band(v)] or feasible, key=power)
        i = values.index(best)
        for j in (i - 1, i + 1):
            if 0 <= j < len(values):
                run_summary(_between(best, values[j], log_scale))
        crossing = _closest_crossing(values, error, target_e_mse_mm2)
        if crossing is not None:
            run_summary(_between(*crossing, log_scale))
    values = sorted(summaries)
    feasible = [v for v in values if error(v) <= target_e_mse_mm2]
    band = [v for v in feasible if in_band(v)]
    met = bool(band)
    value = min(band or feasible, key=power) if feasible else min(values, key=error)
    history = [(v, error(v), power(v), summaries[v]["metrics"].get("n_shift")) for v in values]
    return TuningResult(path, value, summaries[value], target_e_mse_mm2, met, history)
