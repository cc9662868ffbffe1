"""The closed loop: PID+FSA tracking and energy, determinism, fused vs generic loop,
progress, cancellation and the stroke check."""

import numpy as np
import pytest

from ddc_core.config import PidFsaConfig, PlantConfig, SimulationConfig
from ddc_core.controllers.pid import pid_update
from ddc_core.simulation import simulate

TIMING_FIELDS = {
    "wall_time_s",
    "real_time_factor",
    "controller_time_median_s",
    "controller_time_p99_s",
    "controller_time_max_s",
}


def physics(result) -> dict:
    """The metrics without the wall-clock fields."""
    return {k: v for k, v in result.metrics.model_dump().items() if k not in TIMING_FIELDS}


def assert_same_run(a, b):
    assert a.status == b.status and a.message == b.message
    assert a.timeseries.keys() == b.timeseries.keys()
    for name in a.timeseries:
        np.testing.assert_array_equal(a.timeseries[name], b.timeseries[name], err_msg=name)
    assert physics(a) == physics(b)


class ConstantLevel:
    """A user's controller: always the same level."""

    def __init__(self, level: int, sample_time_s: float = 0.01):
        self.level = level
        self.sample_time_s = sample_time_s
        self.calls = 0

    def reset(self, plant):
        self.calls = 0

    def step(self, t_s, state, reference):
        self.calls += 1
        return self.level

    def stats(self):
        return {"calls": self.calls}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ideal", "hydraulic"])
def test_pid_fsa_tracks_the_default_trajectory(kind):
    result = simulate(SimulationConfig(plant=PlantConfig(kind=kind)))
    assert result.ok and result.message == "simulated 38 s"
    m = result.metrics
    assert m.simulated_s == pytest.approx(38.0)
    assert m.e_rms_mm < 3.0
    assert m.e_max_mm < 10.0
    ts = result.timeseries
    # eq. 24 from the output time series (100 Hz) agrees with the metric (1 kHz record).
    sampled = np.mean((ts["x_ref_m"] - ts["x_m"]) ** 2) * 1e6
    assert sampled == pytest.approx(m.e_mse_mm2, rel=0.05)
    assert ts["t_s"][-1] == pytest.approx(38.0)
    assert np.max(ts["x_ref_m"]) == pytest.approx(0.10)
    assert np.min(ts["x_ref_m"]) == pytest.approx(-0.08)
    assert np.max(ts["x_m"]) > 0.095
    assert abs(ts["x_m"][-1]) < 3e-3
    assert m.n_shift > 100  # a discrete drive tracks by shifting


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ideal", "hydraulic"])
def test_w4_75_draws_less_energy_than_w4_0(kind):
    def run(w4):
        return simulate(
            SimulationConfig(plant=PlantConfig(kind=kind), controller=PidFsaConfig(w4=w4))
        ).metrics

    greedy, thrifty = run(0.0), run(75.0)
    # Tab. 3's direction: weighing the shift loss saves energy and shifts.
    assert thrifty.p_used_kw < 0.8 * greedy.p_used_kw
    assert thrifty.energy.shift_loss_kj < greedy.energy.shift_loss_kj
    assert thrifty.n_shift < greedy.n_shift
    assert thrifty.e_rms_mm < 3.0


def test_same_config_gives_identical_arrays():
    config = SimulationConfig(plant=PlantConfig(kind="hydraulic"), duration_s=5.0)
    assert_same_run(simulate(config), simulate(config))


@pytest.mark.parametrize("kind", ["ideal", "hydraulic"])
def test_fused_pid_loop_equals_the_generic_step_loop(kind):
    config = SimulationConfig(
        plant=PlantConfig(kind=kind), controller=PidFsaConfig(w4=20.0), duration_s=6.0
    )
    fused, generic = simulate(config), simulate(config, fused=False)
    assert_same_run(fused, generic)
    assert generic.metrics.controller_time_median_s is not None
    assert fused.metrics.controller_steps == generic.metrics.controller_steps == 6000


def test_pid_discretisation_matches_its_closed_form():
    kc, kp, ki, kd, tau, h = 40e6, 1.0, 1.0, 0.5, 0.064, 1e-3
    gains = np.array([kc, kp, ki, kd, tau, h])
    memory, error = np.zeros(3), 1e-4  # small enough never to saturate
    forces = [pid_update(memory, error, gains, -329.2e3, 381.2e3) for _ in range(200)]
    k = np.arange(200)
    integral = k * ki * error * h  # forward Euler: sample k sees the sum of k samples
    derivative = kd * error / (tau + h) * (tau / (tau + h)) ** k  # filtered step response
    np.testing.assert_allclose(forces, kc * (kp * error + integral + derivative), rtol=1e-12)


def test_pid_anti_windup_freezes_the_integral_while_saturated():
    gains = np.array([40e6, 1.0, 1.0, 0.5, 0.064, 1e-3])
    f_min, f_max = -329.2e3, 381.2e3
    memory = np.zeros(3)
    # 2 s at a 20 mm error asks for 800 kN: the force sits at level 27's 381.2 kN.
    held = [pid_update(memory, 0.02, gains, f_min, f_max) for _ in range(2000)]
    assert held == [f_max] * 2000
    assert memory[0] == 0.0  # without anti-windup it would hold 0.04 m s
    # As soon as the error shrinks the output leaves saturation (no wound-up integral).
    after = [pid_update(memory, 0.002, gains, f_min, f_max) for _ in range(300)]
    assert after[-1] < f_max
    assert memory[0] == pytest.approx(300 * 0.002 * 1e-3)
    # Saturated but with the error pulling back inside, the integral keeps integrating.
    memory = np.array([0.05, 0.0, 0.0])
    pid_update(memory, -0.001, gains, f_min, f_max)
    assert memory[0] == pytest.approx(0.05 - 0.001e-3)


def test_fused_loop_runs_a_last_sample_cut_short_by_the_duration():
    # 2.0006 s at 0.2 ms is 10003 plant steps: 2000 whole PID samples and one of 3 steps.
    config = SimulationConfig(plant=PlantConfig(kind="hydraulic"), duration_s=2.0006)
    fused, generic = simulate(config), simulate(config, fused=False)
    assert fused.metrics.simulated_s == pytest.approx(2.0006)
    assert fused.metrics.controller_steps == generic.metrics.controller_steps == 2001
    assert_same_run(fused, generic)


@pytest.mark.slow
def test_progress_is_monotone_and_reaches_one():
    seen = []
    result = simulate(SimulationConfig(duration_s=20.0), progress=seen.append, fused=False)
    assert result.ok
    assert len(seen) >= 2
    assert seen[-1] == 1.0
    assert all(0.0 <= f <= 1.0 for f in seen)
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False))
    fused_seen = []
    simulate(SimulationConfig(duration_s=20.0), progress=fused_seen.append)
    assert fused_seen[-1] == 1.0 and fused_seen == sorted(fused_seen)


@pytest.mark.parametrize("fused", [True, False])
def test_should_stop_cancels_the_run(fused):
    polls = []

    def stop():
        polls.append(1)
        return len(polls) > 3

    result = simulate(SimulationConfig(), should_stop=stop, fused=fused)
    assert result.status == "cancelled" and not result.ok
    assert 0.0 < result.metrics.simulated_s < 10.0
    assert result.message.startswith("cancelled after")
    assert result.timeseries["t_s"][-1] <= result.metrics.simulated_s + 1e-9


@pytest.mark.parametrize("fused", [True, False])
def test_leaving_the_stroke_is_reported(fused):
    # W4 so large that the FSA never leaves level 27 (+381 kN): the lightly damped load
    # overshoots its rest position 0.152 m past the 0.25 m stroke.
    config = SimulationConfig(controller=PidFsaConfig(w4=1e6), initial_level=27)
    result = simulate(config, fused=fused)
    assert result.status == "stroke_exceeded" and not result.ok
    assert "left the stroke" in result.message and "0.25 m" in result.message
    m = result.metrics
    assert 0.5 < m.simulated_s < 3.0
    assert m.controller_steps == round(m.simulated_s / 1e-3)
    assert m.n_shift == 0
    x = result.timeseries["x_m"]
    assert np.all(np.abs(x[:-1]) <= 0.25)
    assert x[-1] > 0.24
    assert simulate(config, fused=not fused).message == result.message


def test_user_controller_drives_the_generic_loop():
    controller = ConstantLevel(20)
    config = SimulationConfig(duration_s=2.0, initial_level=20)
    result = simulate(config, controller=controller)
    assert result.ok
    assert result.metrics.controller_steps == controller.calls == 200
    assert result.metrics.controller == {"calls": 200}
    assert result.metrics.n_shift == 0
    np.testing.assert_array_equal(result.timeseries["level"], 20.0)
    force = result.timeseries["force_n"][0]
    # Under a constant force from rest the load first accelerates toward F/K.
    assert np.all(np.sign(result.timeseries["x_m"][1:]) == np.sign(force))


def test_a_controller_answering_a_bad_level_is_an_error():
    with pytest.raises(ValueError, match="allowed 1..27"):
        simulate(SimulationConfig(duration_s=1.0), controller=ConstantLevel(28))


def test_initial_level_defaults_to_least_force_and_can_be_set():
    result = simulate(SimulationConfig(duration_s=0.5))
    assert result.timeseries["level"][0] == 12  # -2.0 kN, the level nearest zero force
    chosen = simulate(SimulationConfig(duration_s=0.5, initial_level=3))
    assert chosen.timeseries["level"][0] == 3
    assert chosen.timeseries["force_n"][0] == pytest.approx(-231.6e3)


def test_stored_result_round_trips_at_float32_precision():
    result = simulate(SimulationConfig(plant=PlantConfig(kind="hydraulic"), duration_s=3.0))
    blob = result.to_npz_bytes()
    back = type(result).timeseries_from_npz_bytes(blob)
    assert list(back) == list(result.timeseries)
    for name, values in result.timeseries.items():
        np.testing.assert_array_equal(back[name], values.astype(np.float32), err_msg=name)
    raw_float32_bytes = sum(v.size * 4 for v in result.timeseries.values())
    assert len(blob) < 0.8 * raw_float32_bytes
