"""Fig. 3-4: python-control's frequency response against numpy's own eq. 18-20."""

from __future__ import annotations

import numpy as np
import pytest

from ddc_core.config import PidFsaConfig, SystemConfig
from ddc_core.reproduce.control_figures import (
    OMEGA_RAD_S,
    bode,
    loop_margins,
    transfer_functions,
    write_control_figures,
)

SYSTEM, PID, TAU_F = SystemConfig(), PidFsaConfig(), 0.008


def _numpy_loop(w):
    """Eq. 18, 19 (as the usual PID) and 20 evaluated at s = j w by hand."""
    s = 1j * w
    plant = 1.0 / (SYSTEM.mass_kg * s**2 + SYSTEM.damping_ns_per_m * s + SYSTEM.stiffness_n_per_m)
    lag = 1.0 / (TAU_F * s + 1.0)
    pid = PID.kc * (PID.kp + PID.ki / s + PID.kd * s / (PID.tau_d_s * s + 1.0))
    return plant, lag, pid


@pytest.mark.parametrize("name", ["G_p", "K G_p G_f", "G_c", "L"])
def test_frequency_response_matches_numpy(name):
    tfs = transfer_functions(SYSTEM, PID, TAU_F)
    picks = [5, 120, 250, 399]  # 0.1 .. 1000 rad/s
    plant, lag, pid = _numpy_loop(OMEGA_RAD_S[picks])
    expected = {
        "G_p": plant,
        "K G_p G_f": SYSTEM.stiffness_n_per_m * plant * lag,
        "G_c": pid,
        "L": pid * lag * plant,
    }[name]
    mag_db, phase_deg = bode(tfs[name])
    np.testing.assert_allclose(mag_db[picks], 20 * np.log10(np.abs(expected)), atol=1e-6)
    wrapped = np.angle(np.exp(1j * np.radians(phase_deg[picks])))
    np.testing.assert_allclose(wrapped, np.angle(expected), atol=1e-6)


def test_margins_sit_where_numpy_says_the_crossovers_are():
    margins = loop_margins(transfer_functions(SYSTEM, PID, TAU_F)["L"])
    plant, lag, pid = _numpy_loop(
        np.array([margins["gain_crossover_rad_s"], margins["phase_crossover_rad_s"]])
    )
    loop = pid * lag * plant
    assert abs(loop[0]) == pytest.approx(1.0, rel=1e-4)
    assert np.degrees(np.angle(loop[0])) + 180 == pytest.approx(
        margins["phase_margin_deg"], abs=1e-2
    )
    assert np.angle(loop[1]) == pytest.approx(np.pi, abs=1e-4) or np.angle(
        loop[1]
    ) == pytest.approx(-np.pi, abs=1e-4)
    assert -20 * np.log10(abs(loop[1])) == pytest.approx(margins["gain_margin_db"], abs=1e-3)
    # A slower force lag costs phase: the design loses margin as tau_f grows.
    slower = loop_margins(transfer_functions(SYSTEM, PID, 4 * TAU_F)["L"])
    assert slower["phase_margin_deg"] < margins["phase_margin_deg"]


def test_figures_and_csv_are_written(tmp_path):
    (tmp_path / "data").mkdir()
    info = write_control_figures(tmp_path, SYSTEM, PID, TAU_F)
    for name in ("fig3.png", "fig4.png"):
        assert (tmp_path / name).read_bytes().startswith(b"\x89PNG")
    rows = (tmp_path / "data" / "fig3_fig4_bode.csv").read_text().splitlines()
    assert len(rows) == len(OMEGA_RAD_S) + 1
    # The closed loop settles to the reference (integral action), the load alone rings.
    step = np.loadtxt(tmp_path / "data" / "fig4d_step.csv", delimiter=",", skiprows=1)
    assert step[-1, 1] == pytest.approx(1.0, abs=0.02)
    assert info["load_step"]["overshoot_pct"] > 50
