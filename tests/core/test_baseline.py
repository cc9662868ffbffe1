"""The PID+FSA baseline: hold margins, the measured shift settling, the fair ratio."""

from __future__ import annotations

import pytest

from ddc_core.config import DEFAULT_TAU_F_S, PidFsaConfig, SystemConfig
from ddc_core.reproduce.baseline import fair_ratios, sampled_margins, shift_response
from ddc_core.reproduce.control_figures import loop_margins, transfer_functions
from ddc_core.reproduce.fronts import Run

SYSTEM, PID = SystemConfig(), PidFsaConfig()


def test_a_short_hold_keeps_the_continuous_margins_and_a_long_one_loses_them():
    continuous = loop_margins(transfer_functions(SYSTEM, PID, DEFAULT_TAU_F_S)["L"])
    short = sampled_margins(SYSTEM, PID, DEFAULT_TAU_F_S, 1e-6)
    assert short["zoh_gain_margin_db"] == pytest.approx(continuous["gain_margin_db"], abs=0.05)
    assert short["zoh_phase_margin_deg"] == pytest.approx(continuous["phase_margin_deg"], abs=0.1)
    by_period = [sampled_margins(SYSTEM, PID, DEFAULT_TAU_F_S, t) for t in (0.01, 0.03, 0.05)]
    gains = [m["zoh_gain_margin_db"] for m in by_period]
    assert gains == sorted(gains, reverse=True)
    assert by_period[0]["stable"] and not by_period[-1]["stable"]
    # The paper's 50 ms hold acts like a 25 ms delay: both readings lose the loop.
    assert by_period[-1]["delay_phase_margin_deg"] < 0 < by_period[0]["delay_phase_margin_deg"]


def test_shift_settling_is_measured_from_the_model():
    default = shift_response(SYSTEM)
    assert 0.005 < default["tau_63_s"] < default["settle_s"] < 0.03
    # Three times the compliance (V / beta) settles about three times slower.
    soft = shift_response(SYSTEM.model_copy(update={"bulk_modulus_pa": SYSTEM.bulk_modulus_pa / 3}))
    assert soft["settle_s"] == pytest.approx(3 * default["settle_s"], rel=0.15)


def _row(w4, e, p):
    return {"w4": w4, "e_mse_mm2": e, "p_used_kw": p, "n_shift": 100, "status": "completed"}


def test_fair_ratio_takes_the_best_allowed_period_only():
    study = {
        "periods": [
            {"fsa_period_s": 0.01, "respects_settling": False, "runs": [_row(100, 1.0, 0.5)]},
            {
                "fsa_period_s": 0.02,
                "respects_settling": True,
                "runs": [_row(0, 1.0, 8.0), _row(180, 1.5, 1.3), _row(500, 4.0, 0.9)],
            },
            {"fsa_period_s": 0.05, "respects_settling": True, "runs": [_row(180, 2.9, 4.8)]},
        ]
    }
    mpc = {"mpc1": [Run(1e-5, 2.9, 0.45, 60)], "mpc2": [Run(3e-3, 3.5, 0.2, 50)]}
    fair = fair_ratios(study, mpc, 3.0)
    assert fair["pid_period_s"] == 0.02 and fair["pid"]["p_used_kw"] == 1.3
    assert fair["ratios"]["mpc1"] == pytest.approx(1.3 / 0.45)
    assert fair["ratios"]["mpc2"] is None  # no MPC2 run at e_mse <= 3 mm^2
