"""The e(t) chart's series: band per time, beyond-band only outside, sample marks."""

import numpy as np
import pytest

from ddc_core.config import Mpc2Config, PidFsaConfig, SimulationConfig
from web.error_chart import error_chart, nice_limit
from web.live import SettingsSpan


def window(e_mm):
    t = np.arange(len(e_mm)) * 0.02
    return {"t_s": t, "x_ref_m": np.asarray(e_mm) / 1e3, "x_m": np.zeros(len(e_mm))}


def span(start, controller, t0=None):
    return SettingsSpan(start, SimulationConfig(controller=controller), start if t0 is None else t0)


def test_the_band_follows_the_delta_in_effect_at_each_time():
    e = np.full(100, 4.0)  # 2 s at 4 mm; delta 5 mm until t = 1 s, then 1 mm
    spans = [span(0.0, Mpc2Config(delta_m=5e-3)), span(1.0, Mpc2Config(delta_m=1e-3), t0=0.0)]
    chart = error_chart(window(e), spans)
    t = chart.t_s
    assert set(chart.upper_mm[t < 1.0 - 1e-9]) == {5.0} and set(chart.upper_mm[t >= 1.0]) == {1.0}
    assert np.array_equal(chart.lower_mm, -chart.upper_mm)
    # Beyond the band only after the change, and there it is e itself.
    assert np.isnan(chart.beyond_mm[t < 1.0 - 1e-9]).all()
    assert np.array_equal(chart.beyond_mm[t >= 1.0], e[t >= 1.0])


def test_marks_sit_at_the_controllers_samples_and_the_band_is_absent_without_mpc2():
    e = np.linspace(-2.0, 2.0, 100)
    spans = [span(0.0, PidFsaConfig()), span(0.5, Mpc2Config(delta_m=3e-3, sample_time_s=0.1))]
    chart = error_chart(window(e), spans)
    marked = chart.t_s[np.isfinite(chart.samples_mm)]
    assert marked == pytest.approx(0.5 + 0.1 * np.arange(15))  # 0.5 .. 1.9 s, every T_s
    at = np.isfinite(chart.samples_mm)
    assert np.array_equal(chart.samples_mm[at], chart.e_mm[at])
    assert np.isnan(chart.upper_mm[chart.t_s < 0.5 - 1e-9]).all()  # PID+FSA: no band
    assert chart.y_limit_mm >= 1.25 * 3.0 and chart.y_limit_mm >= 2.0


def test_the_y_limit_is_a_round_number_that_holds_e_and_the_band():
    assert [nice_limit(v) for v in (0.2, 1.0, 1.1, 2.5, 3.75, 7.0, 12.0)] == [1, 1, 2, 3, 5, 10, 20]
    chart = error_chart(window([0.0, 0.1, -0.05]), [span(0.0, PidFsaConfig())])
    assert chart.y_limit_mm == 1.0  # a still load: the axis shows +-1 mm, not "0"
    assert not np.isnan(chart.e_mm).any()
