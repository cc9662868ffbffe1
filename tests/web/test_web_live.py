"""The live session's stepping loop: same numbers as a batch run, live retuning."""

import numpy as np
import pytest

from ddc_core.config import (
    Mpc1Config,
    Mpc2Config,
    PidFsaConfig,
    PlantConfig,
    SimulationConfig,
    SystemConfig,
)
from ddc_core.simulation import build_controller, simulate
from ddc_core.trajectory import Trajectory
from web.live import LiveSimulation, LoopingReference
from web.presets import TRAJECTORY_PRESETS


class FakeMpc:
    """Stands in for ``ddc_core.controllers.mpc.Mpc`` (built on another branch): the same
    interface, with a plain policy, the level nearest the spring force K x_ref."""

    def __init__(self, config):
        self.config = config
        self.sample_time_s = config.sample_time_s
        self.w1 = getattr(config, "w1", None)
        self.updates = []

    def reset(self, plant):
        self.plant = plant

    def update(self, **params):
        self.updates.append(params)
        for key, value in params.items():
            setattr(self, key, value)

    def step(self, t_s, state, reference):
        x_ref = float(reference.sample(t_s)[0][0])
        force = self.plant.system.stiffness_n_per_m * x_ref
        return int(np.argmin(np.abs(self.plant.levels.forces_n - force))) + 1

    def stats(self):
        return {}


def fake_factory(config):
    if config.controller.kind == "pid":
        return build_controller(config)
    return FakeMpc(config.controller)


# Record every 1 ms sample in both, so that every batch sample has its live twin.
SAME_SAMPLE_CONFIGS = {
    "pid-ideal": SimulationConfig(duration_s=5.0, output_rate_hz=1000.0),
    "pid-hydraulic": SimulationConfig(
        plant=PlantConfig(kind="hydraulic"),
        controller=PidFsaConfig(w4=20.0),
        duration_s=5.0,
        output_rate_hz=1000.0,
    ),
    # 5 samples per PID sample: a fused call must not run past the record buffer's end.
    "pid-5ms": SimulationConfig(
        controller=PidFsaConfig(sample_time_s=0.005), duration_s=5.0, output_rate_hz=1000.0
    ),
    "user-controller": SimulationConfig(
        controller=Mpc1Config(), duration_s=5.0, output_rate_hz=1000.0
    ),
}


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("name", SAME_SAMPLE_CONFIGS)
def test_live_and_batch_runs_give_the_same_samples_and_metrics(name, fused):
    config = SAME_SAMPLE_CONFIGS[name]
    batch = simulate(config, controller=fake_factory(config), fused=fused)
    live = LiveSimulation(config, fake_factory, sample_period_s=1e-3, fused=fused)
    for until in (0.0137, 0.5, 1.2345, 2.2, 4.1, 5.0):  # frames of uneven length
        live.advance(until)
    assert live.t_s == pytest.approx(5.0, abs=1e-12)
    window, series = live.history(), batch.timeseries
    assert len(window["t_s"]) == len(series["t_s"]) == 5001  # more than one 4096-row buffer
    for column in ("t_s", "x_m", "x_ref_m", "level", "p1_pa", "p2_pa", "p3_pa"):
        np.testing.assert_array_equal(window[column], series[column], err_msg=column)
    live_m, batch_m = live.metrics(), batch.metrics
    for figure in ("e_rms_mm", "e_max_mm", "p_used_kw", "e_used_kj", "n_shift"):
        assert getattr(live_m, figure) == getattr(batch_m, figure), figure
    assert batch_m.n_shift > 0 and batch_m.e_rms_mm > 0


def test_live_metrics_take_every_1_ms_sample_while_the_plots_take_one_per_20_ms():
    config = SAME_SAMPLE_CONFIGS["pid-hydraulic"]
    batch = simulate(config)
    live = LiveSimulation(config)  # 20 ms plot samples, the default
    for until in (0.7, 2.9, 5.0):
        live.advance(until)
    assert np.allclose(np.diff(live.history()["t_s"]), 0.02)
    m = live.metrics()
    assert (m.e_rms_mm, m.e_max_mm, m.e_used_kj) == (
        batch.metrics.e_rms_mm,
        batch.metrics.e_max_mm,
        batch.metrics.e_used_kj,
    )


def test_w4_change_applies_at_the_next_step_without_restarting():
    live = LiveSimulation(SimulationConfig())
    live.advance(0.5)
    controller, t_before = live.controller, live.t_s
    version = live.request(live.config.model_copy(update={"controller": PidFsaConfig(w4=80.0)}))
    assert live.controller.w4 == 0.0  # queued, not yet applied
    live.advance(0.52)
    assert live.controller is controller  # same PID memory, new weight
    assert live.controller.w4 == 80.0
    assert live.applied_version == version and live.frame().settings_version == version
    assert live.t_s > t_before  # time went on


def test_tunable_mpc_weight_updates_and_timing_change_rebuilds():
    live = LiveSimulation(SimulationConfig(controller=Mpc1Config()), fake_factory)
    live.advance(0.3)
    first = live.controller
    live.request(live.config.model_copy(update={"controller": Mpc1Config(w1=1e-3)}))
    live.advance(0.5)
    assert live.controller is first and first.updates == [{"w1": 1e-3}]
    live.request(
        live.config.model_copy(
            update={"controller": Mpc1Config(w1=1e-3, sample_time_s=0.05, horizon_s=0.5)}
        )
    )
    live.advance(0.7)
    assert live.controller is not first
    assert live.controller.sample_time_s == 0.05 and live.controller.w1 == 1e-3
    assert live.t_s > 0.69  # no restart


def test_plant_change_keeps_the_load_state_and_the_counters():
    live = LiveSimulation(SimulationConfig())
    live.advance(3.0)
    before = live.plant.state
    shifts, energy = live.metrics().n_shift, live.metrics().e_used_kj
    live.request(live.config.model_copy(update={"plant": PlantConfig(kind="hydraulic")}))
    live.advance(3.001)  # one 20 ms sample on the new plant
    assert live.plant.kind == "hydraulic"
    # Same place and speed, moved on by at most one sample's travel.
    assert live.plant.state.x_m == pytest.approx(before.x_m + 0.02 * before.v_m_s, abs=1e-3)
    live.advance(4.0)
    assert live.t_s == pytest.approx(4.0, abs=0.021)
    assert live.metrics().n_shift >= shifts
    assert live.metrics().e_used_kj != energy
    t = live.history()["t_s"]
    assert np.all(np.diff(t) > 0)  # one clock across the plant change


def test_trajectory_change_restarts_the_reference_at_the_present_time():
    live = LiveSimulation(SimulationConfig())
    live.advance(4.5)  # default chain is moving to +0.10 m
    assert live.frame().x_ref_m > 0.06
    name = "fine steps +-5 mm (12 s)"
    live.request(live.config.model_copy(update={"trajectory": TRAJECTORY_PRESETS[name]}))
    live.advance(4.501)
    t_switch = live.reference.t0_s
    assert t_switch == pytest.approx(4.5, abs=0.021)
    ref = Trajectory(TRAJECTORY_PRESETS[name])
    assert live.frame().x_ref_m == pytest.approx(float(ref.sample(live.t_s - t_switch)[0][0]))


def test_looping_reference_repeats_after_its_end():
    traj = Trajectory(TRAJECTORY_PRESETS["steps +-50 mm (16 s)"])
    loop = LoopingReference(traj, t0_s=2.0)
    t = np.array([3.0, 7.5, 12.0])
    np.testing.assert_allclose(loop.sample(t + traj.duration_s)[0], traj.sample(t - 2.0)[0])
    np.testing.assert_allclose(loop.sample(1.0)[0], traj.sample(0.0)[0])  # before t0


def test_leaving_the_stroke_stops_with_a_message_and_reset_restarts():
    class FullForce(FakeMpc):
        def step(self, t_s, state, reference):
            return self.plant.levels.count

    soft = SystemConfig(stiffness_n_per_m=1e6)  # F_max / K = 0.38 m > 0.25 m stroke
    live = LiveSimulation(
        SimulationConfig(system=soft, controller=Mpc1Config()), lambda c: FullForce(c.controller)
    )
    live.advance(10.0)
    assert live.status == "stroke_exceeded"
    assert "left the stroke" in live.frame().message
    t_stop = live.t_s
    assert live.advance(20.0) == t_stop  # stays stopped
    live.request_reset()
    live.advance(0.1)
    assert live.status == "running" and live.t_s == pytest.approx(0.1, abs=0.021)
    assert live.metrics().n_shift <= 1


def test_window_holds_the_last_seconds_in_time_order():
    live = LiveSimulation(SimulationConfig(), sample_period_s=0.02, window_s=1.0)
    live.advance(2.5)
    h = live.history()
    assert len(h["t_s"]) == 50
    assert h["t_s"][-1] == pytest.approx(2.5) and h["t_s"][0] == pytest.approx(1.52)
    assert np.all(np.diff(h["t_s"]) > 0)
    assert set(h) >= {"x_m", "x_ref_m", "level", "power_w", "energy_j", "p1_pa", "p3_pa"}
    # Cumulative energy is the integral of the sampled power.
    np.testing.assert_allclose(np.diff(h["energy_j"]), h["power_w"][1:] * 0.02, rtol=1e-9)
    m = live.metrics()
    assert m.p_used_kw == pytest.approx(m.e_used_kj / live.t_s)
    assert m.solve_time_last_s > 0 and m.solve_time_mean_s > 0  # decisions were timed


def test_a_controller_error_stops_the_session_with_status_error_and_reset_restarts():
    class Crashing(FakeMpc):
        def step(self, t_s, state, reference):
            if t_s >= 0.5:
                raise RuntimeError("solver crashed")
            return super().step(t_s, state, reference)

    live = LiveSimulation(
        SimulationConfig(controller=Mpc1Config()), lambda c: Crashing(c.controller)
    )
    assert live.advance(2.0) == pytest.approx(0.5)
    assert live.status == "error" and live.frame().status == "error"
    assert "solver crashed" in live.frame().message
    live.request_reset()
    live.advance(0.3)
    assert live.status == "running" and live.t_s == pytest.approx(0.3)


def test_a_controller_that_cannot_be_built_is_status_error_not_a_dead_thread():
    def picky(config):
        if config.controller.kind == "mpc2":
            raise ValueError("no MPC2 today")
        return fake_factory(config)

    live = LiveSimulation(SimulationConfig(controller=Mpc1Config()), picky)
    live.advance(0.3)
    live.request(live.config.model_copy(update={"controller": Mpc2Config()}))
    live.advance(0.6)
    assert live.status == "error" and "no MPC2 today" in live.message


@pytest.mark.slow
def test_a_frame_costs_the_same_after_10000_mpc_steps_as_after_100():
    """Whole-history work per frame would make the long session's frames dearer: the
    two sessions' frames are timed in turns, in one run, and compared as a ratio. The
    long session holds 100 times the short one's steps, ten times its 10 s window."""
    import time

    from ddc_core.controllers.mpc import Mpc

    config = SimulationConfig.model_validate(
        {
            "controller": {"kind": "mpc1", "sample_time_s": 0.01, "horizon_s": 0.01},
            "plant": {"kind": "ideal", "step_s": 0.01},
        }
    )
    short, long = LiveSimulation(config), LiveSimulation(config)
    short.advance(1.0)
    long.advance(100.0)  # 10,000 MPC steps
    assert isinstance(long.controller, Mpc)
    assert short.controller.stats()["steps"] == 100
    assert long.controller.stats()["steps"] == 10_000
    assert long.window_s == 10.0

    def cost(sim) -> float:
        start = time.perf_counter()
        sim.frame()
        return time.perf_counter() - start

    times = {id(short): [], id(long): []}
    for _ in range(300):
        for sim in (short, long):
            times[id(sim)].append(cost(sim))
    ratio = np.median(times[id(long)]) / np.median(times[id(short)])
    assert ratio < 2.0, f"frame after 10,000 steps costs {ratio:.2f}x the frame after 100"
