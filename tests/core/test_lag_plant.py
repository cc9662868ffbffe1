"""The lag plant (eq. 20): the force follows its level as a first-order step."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ddc_core.config import SimulationConfig, SystemConfig
from ddc_core.plants import Plant
from ddc_core.simulation import simulate


def _step(kind: str, tau_f_s: float, step_s: float, duration_s: float):
    plant = Plant(SystemConfig(), kind, step_s, tau_f_s)
    levels = plant.levels
    start, end = levels.nearest_zero_level(), len(levels.forces_n)  # 1-based levels
    plant.reset(start)
    n = int(round(duration_s / step_s))
    rec = np.zeros((n, 3 + plant.n_chambers + plant.n_lines))
    plant.advance(end, n, rec, np.zeros(n, dtype=np.int64), 0, 1)
    t = np.arange(1, n + 1) * step_s
    return t, rec[:, 2], levels.forces_n[start - 1], levels.forces_n[end - 1], rec[:, 0]


@pytest.mark.parametrize("tau_f_s", [0.004, 0.02])
def test_lag_force_is_the_closed_form_first_order_step(tau_f_s):
    t, force, f0, f1, _ = _step("lag", tau_f_s, 1e-3, 5 * tau_f_s)
    expected = f1 + (f0 - f1) * np.exp(-t / tau_f_s)
    np.testing.assert_allclose(force, expected, rtol=0, atol=1e-9 * abs(f1 - f0))


def test_lag_position_approaches_the_ideal_plant_as_tau_f_shrinks():
    """The load sees the lagged force: a slower lag moves it less at first, and a tiny
    lag gives the ideal plant's motion."""
    _, _, _, _, x_ideal = _step("ideal", 1.0, 1e-4, 0.1)
    _, _, _, _, x_fast = _step("lag", 1e-5, 1e-4, 0.1)
    _, _, _, _, x_slow = _step("lag", 0.02, 1e-4, 0.1)
    np.testing.assert_allclose(x_fast, x_ideal, rtol=0, atol=1e-3 * x_ideal.max())
    assert 0 < x_slow[-1] < 0.9 * x_ideal[-1]


def test_lag_plant_runs_closed_loop_and_balances_energy():
    config = SimulationConfig.model_validate(
        {
            "controller": {"kind": "pid", "w4": 75.0},
            "plant": {"kind": "lag", "tau_f_s": 0.008},
            "duration_s": 8.0,
        }
    )
    result = simulate(config)
    assert result.status == "completed"
    energy = result.metrics.energy
    # The residual is what the booking leaves over: it is small against every flow.
    assert abs(energy.residual_kj) < 0.01 * energy.drawn_kj
    assert abs(energy.residual_kj) < 0.02 * energy.valve_loss_kj


def test_tau_f_out_of_range_names_the_field():
    with pytest.raises(ValueError, match="tau_f_s"):
        SimulationConfig.model_validate({"plant": {"kind": "lag", "tau_f_s": -1.0}})


def test_cli_runs_the_lag_plant_and_checks_its_flag(capsys):
    from ddc_cli import build_parser, main
    from ddc_core.cli import config_from_args

    argv = [
        "simulate",
        "--plant",
        "lag",
        "--tau-f",
        "0.02",
        "--duration",
        "2",
        "--json",
        "--no-progress",
    ]
    config = config_from_args(build_parser().parse_args(argv))
    assert config.plant.kind == "lag" and config.plant.tau_f_s == 0.02
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "completed"
    assert main(["simulate", "--plant", "ideal", "--tau-f", "0.02"]) == 2
    assert "--tau-f: only for --plant lag" in capsys.readouterr().err


@pytest.mark.parametrize("tau_f_s", [0.008, 0.05])
def test_lag_ledger_closes_with_non_negative_losses(tau_f_s):
    """The whole default trajectory under PID+FSA: the lag books no negative loss and its
    balance closes within 1 % of the net energy, up to tau_f = 50 ms."""
    config = SimulationConfig.model_validate(
        {"controller": {"kind": "pid", "w4": 75.0}, "plant": {"kind": "lag", "tau_f_s": tau_f_s}}
    )
    result = simulate(config)
    assert result.status == "completed"
    energy = result.metrics.energy
    assert energy.motion_loss_kj >= 0.0 and energy.shift_loss_kj > 0.0
    assert abs(energy.residual_kj) <= 0.01 * energy.net_kj
    # Work into the load: its mechanical energy change plus the damper's loss.
    assert energy.piston_work_kj == pytest.approx(
        energy.mechanical_energy_change_kj + energy.damper_loss_kj, rel=1e-3, abs=0.05
    )
