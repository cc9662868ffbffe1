"""The closed-loop engine: retuning, cancellation, status and recorders."""

import numpy as np
import pytest

from ddc_core.config import PidFsaConfig, PlantConfig, SimulationConfig
from ddc_core.controllers.pid import PidFsa
from ddc_core.engine import ClosedLoop
from ddc_core.engine_record import WindowRecorder
from ddc_core.simulation import simulate
from ddc_core.status import RunStatus


class ConstantLevel:
    """A user's controller: always the same level; counts its calls and updates."""

    def __init__(self, level, sample_time_s=0.01):
        self.level = level
        self.sample_time_s = sample_time_s
        self.calls = 0

    def reset(self, setup):
        self.setup = setup

    def step(self, t_s, state, reference):
        self.calls += 1
        return self.level

    def update(self, **fields):
        raise AssertionError("not live-tunable")

    def stats(self):
        return {"calls": self.calls}


def test_advance_in_pieces_equals_one_run():
    config = SimulationConfig(plant=PlantConfig(kind="hydraulic"), duration_s=1.5)
    whole = ClosedLoop(config)
    whole.advance(1.5)
    pieces = ClosedLoop(config)
    for until in (0.0003, 0.2, 0.7771, 1.5):
        pieces.advance(until)
    assert whole.status == pieces.status == RunStatus.COMPLETED
    for a, b in zip(whole.recorder.table(), pieces.recorder.table(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert whole.metrics().e_rms_mm == pieces.metrics().e_rms_mm


def test_a_live_field_goes_through_update_and_another_change_rebuilds():
    loop = ClosedLoop(SimulationConfig(), endless=True)
    loop.advance(0.5)
    pid = loop.controller
    loop.apply(loop.config.model_copy(update={"controller": PidFsaConfig(w4=50.0)}))
    assert loop.controller is pid and pid.w4 == 50.0 and pid.steps == 500
    loop.apply(loop.config.model_copy(update={"controller": PidFsaConfig(w4=50.0, kp=2.0)}))
    assert loop.controller is not pid and isinstance(loop.controller, PidFsa)
    loop.advance(0.6)
    assert loop.controller.steps == 100  # the new one started at t = 0.5 s


def test_pid_update_refuses_a_field_that_is_not_live():
    loop = ClosedLoop(SimulationConfig())
    with pytest.raises(ValueError, match="kp: not live-tunable for pid"):
        loop.controller.update(kp=2.0)
    with pytest.raises(ValueError, match="w4"):
        loop.controller.update(w4=-1.0)


def test_plant_swap_keeps_time_position_and_counters():
    loop = ClosedLoop(SimulationConfig(), endless=True)
    loop.advance(2.0)
    x, shifts, energy = loop.plant.state.x_m, loop.plant.shifts, loop.metrics().e_used_kj
    loop.apply(loop.config.model_copy(update={"plant": PlantConfig(kind="hydraulic")}))
    assert loop.t_s == pytest.approx(2.0) and loop.plant.kind == "hydraulic"
    assert loop.plant.state.x_m == x and loop.plant.shifts == shifts
    assert loop.metrics().e_used_kj == energy
    loop.advance(2.5)
    assert loop.t_s == pytest.approx(2.5)


def test_a_stop_lands_within_a_few_kernel_calls_even_with_tiny_plant_steps():
    # 1 us hydraulic steps: one simulated second is a million steps (about a second of
    # wall time or more); the engine sizes each kernel call to about 20 ms of wall time,
    # so five polls cover far less than a simulated second.
    for controller in (None, ConstantLevel(12, sample_time_s=0.1)):
        polls = []
        config = SimulationConfig(plant=PlantConfig(kind="hydraulic", step_s=1e-6), duration_s=5.0)
        result = simulate(
            config,
            controller=controller,
            should_stop=lambda polls=polls: polls.append(1) or len(polls) > 5,
        )
        assert result.status == RunStatus.CANCELLED
        assert 0.0 < result.metrics.simulated_s < 0.2


def test_a_controller_error_is_status_error_and_raised():
    class Broken(ConstantLevel):
        def step(self, t_s, state, reference):
            if t_s > 0.3:
                raise RuntimeError("solver crashed")
            return self.level

    loop = ClosedLoop(SimulationConfig(), Broken(12))
    with pytest.raises(RuntimeError, match="solver crashed"):
        loop.advance(1.0)
    assert loop.status == RunStatus.ERROR
    assert "solver crashed" in loop.message and "(step) at t = 0.310 s" in loop.message
    assert loop.advance(2.0) == pytest.approx(0.31)  # stays stopped


def test_status_values_are_plain_strings():
    result = simulate(SimulationConfig(duration_s=0.2))
    assert result.status is RunStatus.COMPLETED and result.status == "completed"
    assert f"{result.status}" == "completed" and result.summary()["status"] == "completed"


def test_window_recorder_keeps_the_newest_rows_in_order_and_their_power():
    window = WindowRecorder(rows=4, n_chambers=1)
    t = np.arange(1, 7) * 0.5
    rows = np.column_stack([t, np.zeros(6), np.zeros(6), np.ones(6), t**2])  # E = t^2
    window.add(t[:2], t[:2], rows[:2], np.arange(2))
    window.add(t[2:], t[2:], rows[2:], np.arange(2, 6))
    h = window.history()
    np.testing.assert_array_equal(h["t_s"], t[2:])
    np.testing.assert_array_equal(h["level"], [2, 3, 4, 5])
    np.testing.assert_allclose(h["power_w"], np.diff(t**2)[1:] / 0.5)
