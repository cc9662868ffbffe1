"""MPC1 and MPC2 in closed loop on the default trajectory, and live tuning."""

import pytest

from ddc_core.config import Mpc2Config, SimulationConfig
from ddc_core.controllers.mpc import Mpc
from ddc_core.plants import Plant
from ddc_core.simulation import simulate


def run(controller: dict, plant: str = "ideal", **extra):
    config = SimulationConfig.model_validate(
        {"controller": controller, "plant": {"kind": plant}} | extra
    )
    return simulate(config)


@pytest.fixture(scope="module")
def mpc1_runs():
    return {w1: run({"kind": "mpc1", "w1": w1}) for w1 in (0.0, 1e-5)}


def test_mpc1_without_energy_weight_tracks_well_under_a_millimetre(mpc1_runs):
    result = mpc1_runs[0.0]
    assert result.status == "completed"
    assert result.metrics.e_rms_mm < 0.3
    assert result.metrics.e_max_mm < 1.0
    stats = result.metrics.controller
    assert stats["steps"] == 380 and stats["unproven_steps"] == 0
    assert stats["prediction_error_max_m"] < 1e-9  # ideal plant: the model is exact


def test_raising_w1_lowers_energy_and_shifts(mpc1_runs):
    plain, weighted = mpc1_runs[0.0].metrics, mpc1_runs[1e-5].metrics
    assert weighted.p_used_kw < 0.5 * plain.p_used_kw
    assert weighted.n_shift < plain.n_shift
    assert weighted.e_mse_mm2 > plain.e_mse_mm2


@pytest.mark.parametrize("delta_mm", [1.0, 3.0])
def test_mpc2_error_stays_near_delta(delta_mm):
    result = run({"kind": "mpc2", "delta_m": delta_mm * 1e-3})
    m = result.metrics
    assert result.status == "completed"
    assert 0.5 * delta_mm < m.e_max_mm < 1.3 * delta_mm
    assert m.controller["unproven_steps"] == 0
    assert m.controller["infeasible_steps"] < 0.1 * m.controller["steps"]


def test_larger_delta_uses_less_energy():
    tight = run({"kind": "mpc2", "delta_m": 1e-3}).metrics
    loose = run({"kind": "mpc2", "delta_m": 5e-3}).metrics
    assert loose.p_used_kw < tight.p_used_kw and loose.e_mse_mm2 > tight.e_mse_mm2


@pytest.mark.parametrize(
    "controller", [{"kind": "mpc2", "delta_m": 3e-3}, {"kind": "mpc1", "w1": 1e-5}]
)
def test_hydraulic_plant_runs_the_trajectory_inside_the_stroke(controller):
    result = run(controller, "hydraulic")
    m = result.metrics
    assert result.status == "completed", result.message
    assert m.simulated_s == pytest.approx(38.0)
    assert m.e_max_mm < 10.0
    # The load-only prediction now differs from the plant, and that is reported.
    assert 0 < m.controller["prediction_error_rms_m"] < 1e-3


def test_de_solver_runs_closed_loop_and_is_counted():
    result = run(
        {"kind": "mpc2", "solver": "de", "de_maxiter": 5, "de_popsize": 5, "horizon_s": 0.3},
        duration_s=1.0,
    )
    stats = result.metrics.controller
    assert result.status == "completed" and stats["solver"] == "de" and stats["steps"] == 10
    assert stats["nodes_total"] > 0


def test_node_budget_is_flagged_in_stats():
    result = run({"kind": "mpc1", "w1": 1e-5, "node_budget": 2, "horizon_s": 1.0}, duration_s=6.0)
    stats = result.metrics.controller
    assert stats["unproven_steps"] > 0 and stats["worst_gap"] > 0


def test_update_changes_weights_live_and_rejects_bad_input():
    config = SimulationConfig.model_validate({"controller": {"kind": "mpc1"}})
    mpc = Mpc(config.controller)
    mpc.reset(Plant(config.system, "ideal", 1e-3))
    mpc.update(w1=2e-5, w2=50.0)
    assert mpc.model.w1 == 2e-5 and mpc.model.energy_weight == pytest.approx(2e-5 / 0.5)
    assert mpc.config.w2 == 50.0
    mpc.update(w2=70.0)  # keeps the W1 set before
    assert (mpc.model.w1, mpc.model.w2, mpc.config.w1) == (2e-5, 70.0, 2e-5)
    with pytest.raises(ValueError, match="horizon_s: not live-tunable"):
        mpc.update(horizon_s=1.0)
    with pytest.raises(ValueError, match="w1"):
        mpc.update(w1=-1.0)
    mpc2 = Mpc(Mpc2Config())
    mpc2.reset(Plant(config.system, "ideal", 1e-3))
    mpc2.update(delta_m=2e-3)
    assert mpc2.model.delta_m == 2e-3
    with pytest.raises(ValueError, match="w1: not live-tunable for mpc2"):
        mpc2.update(w1=1e-5)
