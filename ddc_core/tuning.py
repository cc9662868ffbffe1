"""Tune one controller parameter for a target tracking error, by bisection."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from .config import SimulationConfig
from .sweeps import apply_overrides

__all__ = ["TuningResult", "tune_for_error"]

Evaluate = Callable[[SimulationConfig], dict]


@dataclass
class TuningResult:
    """The tuned value, its run summary and every (value, e_mse) tried."""

    path: str
    value: float
    summary: dict
    target_e_mse_mm2: float
    history: list[tuple[float, float]] = field(default_factory=list)


def tune_for_error(base: SimulationConfig, path: str, target_e_mse_mm2: float, low: float,
                   high: float, evaluate: Evaluate, iterations: int = 10,
                   log_scale: bool = True, rel_tol: float = 0.02) -> TuningResult:
    """Find the value of ``path`` whose run reaches ``target_e_mse_mm2``.

    Assumes e_mse grows with the parameter (W1, delta, W4 all trade error for energy).
    Bisects ``[low, high]`` (geometrically when ``log_scale``) and returns the largest
    value tried whose e_mse stays at or under the target (within ``rel_tol``), i.e. the most energy-saving
    setting that still meets it (``low`` when even that misses it); stops early within
    ``rel_tol`` of the target.

    Parameters
    ----------
    evaluate : callable
        Runs one config and returns its summary (``{"metrics": {...}}``), e.g.
        ``lambda c: run_point(c.model_dump_json())`` or a pool-backed version.
    """
    history: list[tuple[float, float]] = []
    tried: dict[float, dict] = {}

    def run(value: float) -> float:
        tried[value] = evaluate(apply_overrides(base, {path: value}))
        history.append((value, tried[value]["metrics"]["e_mse_mm2"]))
        return history[-1][1]

    lo, hi = low, high
    if run(lo) <= target_e_mse_mm2:
        for _ in range(iterations):
            mid = math.sqrt(lo * hi) if log_scale and lo > 0 else 0.5 * (lo + hi)
            mse = run(mid)
            if abs(mse - target_e_mse_mm2) <= rel_tol * target_e_mse_mm2:
                break
            if mse <= target_e_mse_mm2:
                lo = mid
            else:
                hi = mid
    meeting = [value for value, mse in history if mse <= target_e_mse_mm2 * (1 + rel_tol)]
    value = max(meeting) if meeting else low
    return TuningResult(path, value, tried[value], target_e_mse_mm2, history)
