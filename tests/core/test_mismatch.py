"""A plant with its own truth, and the sensor between it and the controllers."""

import numpy as np
import pytest
from pydantic import ValidationError

from ddc_core.config import SimulationConfig, SystemConfig
from ddc_core.config_mismatch import SENSOR_PERIOD_S
from ddc_core.engine import ClosedLoop
from ddc_core.levels import ForceLevels
from ddc_core.measurement import NOISE_BLOCK, Sensor, noise_block
from ddc_core.plants import Plant, PlantState
from ddc_core.simulation import simulate

TRUTH = {"mass_kg": 500e3, "stiffness_n_per_m": 3000e3, "bulk_modulus_pa": 0.7e9}
STATE = PlantState(0.0, 0.0, np.zeros(3), 1)
SHORT = {"duration_s": 0.6, "plant": {"kind": "hydraulic"}}


class Scripted:
    """Open loop: level 20 until 0.2 s, then 8; remembers what it was told."""

    sample_time_s = 0.01

    def reset(self, setup):
        self.setup = setup
        self.seen = []

    def step(self, t_s, state, reference):
        self.seen.append((t_s, state.x_m, state.v_m_s))
        return 20 if t_s < 0.2 - 1e-9 else 8

    def update(self, **fields):
        raise AssertionError("not live-tunable")

    def stats(self):
        return {}


def _positions(config):
    loop = ClosedLoop(config, Scripted())
    loop.advance(loop.end_t_s)
    return loop, loop.recorder.table()[2][:, 0]


def test_a_mismatched_truth_moves_the_plant_and_matches_a_hand_built_one():
    nominal = SimulationConfig.model_validate(SHORT)
    mismatched = SimulationConfig.model_validate(SHORT | {"truth": TRUTH})
    _, x_nominal = _positions(nominal)
    loop, x_truth = _positions(mismatched)
    assert np.max(np.abs(x_truth - x_nominal)) > 1e-4
    # The controller was handed the nominal model, not the truth.
    assert loop.controller.setup.system == nominal.system
    assert loop.controller.setup.levels.forces_n == pytest.approx(
        loop.plant.levels.forces_n
    )  # same pressures: same levels
    hand = Plant(SystemConfig(**TRUTH), "hydraulic", 2e-4)
    hand.reset(loop.initial_level, 0.0)
    rows = np.zeros((4096, 3 + 3 + 3))
    levels = np.zeros(4096, dtype=np.int64)
    pos = hand.advance(20, 1000, rows, levels, 0, 5)
    pos = hand.advance(8, 2000, rows, levels, pos, 5)
    np.testing.assert_array_equal(rows[:pos, 0], x_truth[1:])


def test_truth_line_pressures_change_the_plant_levels_but_not_the_controllers():
    truth = {"line_pressures_pa": [25e5, 110e5, 170e5]}
    loop, _ = _positions(SimulationConfig.model_validate(SHORT | {"truth": truth}))
    model = np.asarray(loop.controller.setup.levels.forces_n)
    np.testing.assert_array_equal(model, ForceLevels.from_system(SystemConfig()).forces_n)
    assert np.max(np.abs(np.asarray(loop.plant.levels.forces_n) - model)) > 1e3


@pytest.mark.parametrize(
    ("truth", "field"),
    [
        ({"mass_kg": -1.0}, "truth.mass_kg"),
        ({"bulk_modulus_pa": 1e3}, "truth.bulk_modulus_pa"),
        ({"line_pressures_pa": [1e6, 2e6]}, "truth.line_pressures_pa"),
        ({"line_pressures_pa": [3e6, 2e6, 1e7]}, "truth.line_pressures_pa"),
        ({"stiffnes_n_per_m": 1.0}, "stiffnes_n_per_m"),
    ],
)
def test_a_bad_truth_is_refused_naming_the_field(truth, field):
    with pytest.raises(ValidationError, match=field):
        SimulationConfig.model_validate({"truth": truth})


def test_a_bad_sensor_is_refused_naming_the_field():
    with pytest.raises(ValidationError, match="sensor.delay_s"):
        SimulationConfig.model_validate({"sensor": {"delay_s": 0.0015}})
    with pytest.raises(ValidationError, match="position_noise_m"):
        SimulationConfig.model_validate({"sensor": {"position_noise_m": -1.0}})
    with pytest.raises(ValidationError, match="sensor: needs controller.sample_time_s"):
        SimulationConfig.model_validate(
            {
                "plant": {"kind": "hydraulic"},
                "controller": {"kind": "pid", "sample_time_s": 4e-4, "fsa_period_s": 0.0504},
                "sensor": {"velocity": "estimated"},
            }
        )


def test_the_noise_sequence_comes_from_the_seed_whatever_the_blocks():
    config = SimulationConfig.model_validate({"sensor": {"position_noise_m": 1e-4, "seed": 7}})
    whole, pieces = Sensor(config.sensor, 0.0), Sensor(config.sensor, 0.0)
    n = NOISE_BLOCK + 100
    whole.feed(np.zeros(n), np.zeros(n))
    for lo, hi in ((0, 3), (3, 4000), (4000, n)):
        pieces.feed(np.zeros(hi - lo), np.zeros(hi - lo))
    assert whole.count == pieces.count == n + 1
    assert (
        whole.measured(STATE, 1).x_m
        == pieces.measured(STATE, 1).x_m
        == pytest.approx(1e-4 * noise_block(7, 1)[n - NOISE_BLOCK])
    )
    other = Sensor(config.sensor.model_copy(update={"seed": 8}), 0.0)
    other.feed(np.zeros(n), np.zeros(n))
    assert other.measured(STATE, 1).x_m != whole.measured(STATE, 1).x_m


def _measured(controller, sensor):
    config = SimulationConfig.model_validate(
        {"duration_s": 0.5, "controller": controller, "sensor": sensor}
    )
    seen = []

    class Spy(Scripted):
        sample_time_s = config.controller.sample_time_s

    spy = Spy()
    loop = ClosedLoop(config, spy)
    loop.advance(loop.end_t_s)
    t, _, rows, _ = loop.recorder.table()
    truth = dict(zip(np.round(t, 9), rows[:, 0], strict=True))
    for t_s, x_meas, _ in spy.seen:
        seen.append((round(t_s, 9), x_meas - truth[round(t_s, 9)]))
    return dict(seen)


def test_every_controller_of_one_draw_meets_the_same_noise():
    sensor = {"position_noise_m": 5e-5, "seed": 11}
    fast = _measured({"kind": "pid"}, sensor)  # a sample every 1 ms
    slow = _measured({"kind": "mpc2"}, sensor)  # every 100 ms
    assert len(fast) == 500 and len(slow) == 5
    for t_s, noise in slow.items():
        assert fast[t_s] == noise
        index = round(t_s / SENSOR_PERIOD_S)
        assert noise == pytest.approx(5e-5 * noise_block(11, 0)[index], abs=1e-15)
    assert np.std(list(fast.values())) == pytest.approx(5e-5, rel=0.2)


def test_quantisation_delay_and_estimated_velocity():
    sensor = Sensor(
        SimulationConfig.model_validate(
            {"sensor": {"position_resolution_m": 1e-6, "delay_s": 0.003, "velocity": "estimated"}}
        ).sensor,
        0.0,
    )
    t = np.arange(1, 2001) * SENSOR_PERIOD_S
    sensor.feed(0.01 * t + 3e-7, np.full(t.size, 0.01))
    state = sensor.measured(PlantState(0.02, 0.01, np.zeros(3), 1), 5)
    assert state.x_m == pytest.approx(0.01 * t[-4], abs=1e-12)  # 3 ms old, on the 1 um grid
    assert state.v_m_s == pytest.approx(0.01, rel=1e-6)  # the filter has settled on the ramp
    assert state.level == 5


def test_an_ideal_sensor_changes_no_number_and_a_noisy_one_does():
    base = SimulationConfig.model_validate({"duration_s": 1.0, "plant": {"kind": "hydraulic"}})
    plain = simulate(base)
    same = simulate(base.model_copy(update={"sensor": base.sensor.model_copy(update={"seed": 3})}))
    assert same.metrics.e_mse_mm2 == plain.metrics.e_mse_mm2
    noisy = simulate(
        base.model_copy(
            update={"sensor": base.sensor.model_copy(update={"position_noise_m": 5e-5})}
        )
    )
    assert noisy.metrics.e_mse_mm2 != plain.metrics.e_mse_mm2


@pytest.mark.parametrize("plant", ["ideal", "lag", "hydraulic"])
def test_the_fused_pid_reads_the_sensor_as_the_step_by_step_path(plant):
    config = SimulationConfig.model_validate(
        {
            "duration_s": 1.2,
            "plant": {"kind": plant},
            "controller": {"kind": "pid", "w4": 75.0},
            "truth": TRUTH,
            "sensor": {
                "position_noise_m": 5e-5,
                "position_resolution_m": 1e-6,
                "velocity": "estimated",
                "delay_s": 0.002,
                "seed": 4,
            },
        }
    )
    fused, stepped = ClosedLoop(config), ClosedLoop(config, fused=False)
    fused.advance(0.4037)  # in pieces, and across a sample
    fused.advance(fused.end_t_s)
    stepped.advance(stepped.end_t_s)
    for a, b in zip(fused.recorder.table(), stepped.recorder.table(), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(fused.sensor.history, stepped.sensor.history)
    assert fused.metrics().e_mse_mm2 == stepped.metrics().e_mse_mm2
    assert fused.controller_steps == stepped.controller_steps == 1200


def test_a_truth_alone_runs_the_fused_pid_on_the_nominal_model():
    config = SimulationConfig.model_validate(
        {
            "duration_s": 1.0,
            "plant": {"kind": "hydraulic"},
            "truth": TRUTH,
            "controller": {"kind": "pid", "w4": 75.0},
        }
    )
    fused, stepped = simulate(config), simulate(config, fused=False)
    np.testing.assert_array_equal(fused.timeseries["x_m"], stepped.timeseries["x_m"])
    assert fused.metrics.n_shift == stepped.metrics.n_shift > 0
