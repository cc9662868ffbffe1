"""The tuner finds the least-energy setting meeting the error target, whatever the shape."""

from __future__ import annotations

import math

import pytest

from ddc_core.config import SimulationConfig
from ddc_core.tuning import scan_grid, tune_for_error


def _synthetic(error, power):
    """An evaluate() that reads W4 from the config and returns made-up metrics."""
    calls = []

    def evaluate(config: SimulationConfig) -> dict:
        w = config.controller.w4
        calls.append(w)
        return {"metrics": {"e_mse_mm2": error(w), "p_used_kw": power(w)}}

    return evaluate, calls


BASE = SimulationConfig.model_validate({"controller": {"kind": "pid"}})


def test_least_energy_point_of_a_non_monotone_curve():
    # Error rises with w; energy falls to a minimum at w = 60 and rises again, so the
    # largest w meeting the target (w = 200) is NOT the least-energy one.
    evaluate, _ = _synthetic(lambda w: 1.0 + w / 100.0, lambda w: 1.0 + ((w - 60.0) / 50) ** 2)
    result = tune_for_error(
        BASE,
        "controller.w4",
        3.0,
        scan_grid(0, 400, 9, False),
        evaluate,
        refinements=6,
        log_scale=False,
        tolerance=1.0,
    )
    assert result.met
    assert result.value == pytest.approx(60.0, abs=4.0)
    assert all(e <= 3.0 for v, e, p, _ in result.history if v == result.value)
    feasible = [(p, v) for v, e, p, _ in result.history if e <= 3.0]
    assert result.value == min(feasible)[1]


def test_least_energy_point_at_the_common_error():
    # Same curves, tuned to the same error: only e_mse in 2.7..3.0 counts, so the least
    # energy there is at the band's low edge (w = 170), not the unconstrained minimum.
    evaluate, _ = _synthetic(lambda w: 1.0 + w / 100.0, lambda w: 1.0 + ((w - 60.0) / 50) ** 2)
    result = tune_for_error(
        BASE,
        "controller.w4",
        3.0,
        scan_grid(0, 400, 9, False),
        evaluate,
        refinements=8,
        log_scale=False,
        tolerance=0.1,
    )
    assert result.met
    assert 2.7 <= result.summary["metrics"]["e_mse_mm2"] <= 3.0
    assert result.value == pytest.approx(170.0, abs=6.0)
    band = [(p, v) for v, e, p, _ in result.history if 2.7 <= e <= 3.0]
    assert result.value == min(band)[1]


def test_a_band_never_reached_is_not_met():
    # The error jumps from 1 to 5 between two grid values closer than the refinement.
    evaluate, _ = _synthetic(lambda w: 1.0 if w < 100 else 5.0, lambda w: 1.0 / (1 + w))
    result = tune_for_error(
        BASE, "controller.w4", 3.0, [0.0, 99.9, 100.0], evaluate, refinements=2, log_scale=False
    )
    assert not result.met
    below = [(p, v) for v, e, p, _ in result.history if e <= 3.0]
    assert result.value == min(below)[1]  # the least-energy run below the target, flagged
    with pytest.raises(ValueError, match="tolerance"):
        tune_for_error(BASE, "controller.w4", 3.0, [0.0], evaluate, tolerance=0.0)


def test_minimum_at_the_error_limit_is_found_by_bisecting_the_crossing():
    # Energy falls monotonically: the best point is where the error crosses the target.
    evaluate, _ = _synthetic(lambda w: 1.0 + w / 100.0, lambda w: 10.0 / (1.0 + w))
    result = tune_for_error(
        BASE,
        "controller.w4",
        3.0,
        scan_grid(0, 400, 5, False),
        evaluate,
        refinements=8,
        log_scale=False,
    )
    assert result.value == pytest.approx(200.0, abs=2.0)
    assert result.summary["metrics"]["e_mse_mm2"] <= 3.0


def test_unreachable_target_is_reported_not_met():
    evaluate, _ = _synthetic(lambda w: 5.0 + w, lambda w: 1.0)
    result = tune_for_error(
        BASE, "controller.w4", 3.0, [0.0, 10.0, 20.0], evaluate, log_scale=False
    )
    assert not result.met
    assert result.value == 0.0  # the smallest error tried


def test_scan_grid_keeps_zero_and_spans_decades():
    grid = scan_grid(0.0, 1e-3, 5, True)
    assert grid[0] == 0.0 and grid[1] == pytest.approx(1e-5) and grid[-1] == pytest.approx(1e-3)
    assert all(math.isclose(grid[i + 1] / grid[i], 100 ** (1 / 3)) for i in range(1, 4))
    with pytest.raises(ValueError, match="points"):
        scan_grid(0.0, 1.0, 1, False)
