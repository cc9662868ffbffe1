"""From the dashboard's control values to a validated SimulationConfig."""

import pytest
from pydantic import ValidationError

from ddc_core.config import MAX_HORIZON_STEPS, PlantConfig, SimulationConfig
from web.controls import (
    W1_SLIDER,
    W4_SLIDER,
    ControlValues,
    LogSlider,
    config_from_controls,
    snap_horizon_s,
)
from web.presets import TRAJECTORY_PRESETS


def test_log_slider_lowest_position_is_zero_and_others_are_decades():
    s = LogSlider(off_exponent=-3.0, max_exponent=2.0, step=0.1)
    assert s.value(-3.0) == 0.0
    assert s.value(-2.0) == pytest.approx(0.01)
    assert s.value(1.5) == pytest.approx(10**1.5)
    assert s.position(0.0) == -3.0
    assert s.position(100.0) == pytest.approx(2.0)
    assert s.position(1e6) == pytest.approx(2.0)  # clipped to the top
    assert s.position(1e-9) == pytest.approx(-2.9)  # tiny but not zero: not "off"
    for pos in (-2.0, -0.5, 1.0):
        assert s.position(s.value(pos)) == pytest.approx(pos)


def test_slider_ranges_fit_the_config_limits():
    assert W1_SLIDER.value(W1_SLIDER.max_exponent) <= 1.0  # Mpc1Config.w1 <= 1
    assert W4_SLIDER.value(W4_SLIDER.max_exponent) <= 1e6  # PidFsaConfig.w4 <= 1e6


@pytest.mark.parametrize(
    "horizon, ts, expected",
    [(0.5, 0.1, 0.5), (0.47, 0.1, 0.5), (0.01, 0.1, 0.1), (3.0, 0.05, 2.5), (0.6, 0.25, 0.5)],
)
def test_horizon_snaps_to_whole_steps_within_the_limit(horizon, ts, expected):
    assert MAX_HORIZON_STEPS == 50  # (3.0, 0.05) is capped at 50 steps
    assert snap_horizon_s(horizon, ts) == pytest.approx(expected)


def test_pid_values_give_a_pid_config_with_w4_and_keep_other_gains():
    base = SimulationConfig(controller={"kind": "pid", "kc": 3e7})
    cfg = config_from_controls(ControlValues(controller="PID+FSA", w4=50.0), base)
    assert cfg.controller.kind == "pid"
    assert cfg.controller.w4 == 50.0 and cfg.controller.kc == 3e7


def test_mpc_values_give_mpc_configs():
    base = SimulationConfig()
    m1 = config_from_controls(
        ControlValues(controller="MPC1", w1=1e-4, sample_time_s=0.05, horizon_s=0.42), base
    )
    assert m1.controller.kind == "mpc1" and m1.controller.w1 == 1e-4
    assert m1.controller.sample_time_s == 0.05
    assert m1.controller.horizon_s == pytest.approx(0.4)
    m2 = config_from_controls(ControlValues(controller="MPC2", delta_mm=5.0), m1)
    assert m2.controller.kind == "mpc2" and m2.controller.delta_m == pytest.approx(5e-3)


def test_plant_and_trajectory_choices_and_base_fields_survive():
    base = SimulationConfig(system={"mass_kg": 5e5}, plant=PlantConfig(kind="ideal", step_s=5e-4))
    name = "steps +-50 mm (16 s)"
    same = config_from_controls(ControlValues(plant="ideal", trajectory=name), base)
    assert same.plant.step_s == 5e-4  # kept while the kind is the same
    assert same.trajectory == TRAJECTORY_PRESETS[name]
    assert same.system.mass_kg == 5e5
    hyd = config_from_controls(ControlValues(plant="hydraulic"), base)
    assert hyd.plant.kind == "hydraulic" and hyd.plant.resolved_step_s == 2e-4


def test_bad_choices_name_the_field():
    with pytest.raises(ValueError, match="controller"):
        config_from_controls(ControlValues(controller="LQR"), SimulationConfig())
    with pytest.raises(ValueError, match="trajectory"):
        config_from_controls(ControlValues(trajectory="nope"), SimulationConfig())
    with pytest.raises(ValidationError, match="sample_time_s"):
        # 0.0005 s is no whole multiple of the ideal plant's 1 ms step
        config_from_controls(
            ControlValues(controller="MPC1", sample_time_s=0.0005, horizon_s=0.001),
            SimulationConfig(),
        )


def test_every_preset_starts_and_ends_at_rest_at_zero_and_validates():
    from ddc_core.trajectory import Trajectory

    for name, traj in TRAJECTORY_PRESETS.items():
        SimulationConfig(trajectory=traj)
        ref = Trajectory(traj)
        (x0, xe), (v0, ve) = ref.sample([0.0, ref.duration_s])
        assert abs(x0) < 1e-12 and abs(xe) < 1e-9, name
        assert abs(v0) < 1e-3 and abs(ve) < 1e-3, name


def test_live_mpc_gets_its_sample_time_as_the_solver_budget():
    for controller in ("MPC1", "MPC2"):
        cfg = config_from_controls(
            ControlValues(controller=controller, sample_time_s=0.2, horizon_s=0.6),
            SimulationConfig(),
        )
        assert cfg.controller.time_budget_s == pytest.approx(0.2)


def test_the_plant_choice_lists_every_plant_kind_of_the_config():
    import typing

    from web.controls import PLANT_KINDS

    assert PLANT_KINDS == typing.get_args(PlantConfig.model_fields["kind"].annotation)
    assert "lag" in PLANT_KINDS
    for kind in PLANT_KINDS:
        assert (
            config_from_controls(ControlValues(plant=kind), SimulationConfig()).plant.kind == kind
        )


@pytest.mark.parametrize("typed", [0.0, 10.0, 75.0, 180.0, 500.0])
def test_the_sheets_w4_values_are_kept_exactly(typed):
    assert W4_SLIDER.clamp(typed) == typed
    cfg = config_from_controls(ControlValues(controller="PID+FSA", w4=typed), SimulationConfig())
    assert cfg.controller.w4 == typed


@pytest.mark.parametrize("typed", [0.0, 1e-6, 1e-5, 5e-5])
def test_the_sheets_w1_values_are_kept_exactly(typed):
    assert W1_SLIDER.clamp(typed) == typed
    cfg = config_from_controls(ControlValues(controller="MPC1", w1=typed), SimulationConfig())
    assert cfg.controller.w1 == typed


def test_weights_outside_the_range_clamp_to_its_ends_and_zero_stays_zero():
    assert W4_SLIDER.clamp(2e4) == 1e4 and W4_SLIDER.clamp(0.01) == pytest.approx(0.1)
    assert W4_SLIDER.clamp(-3.0) == 0.0
    assert W1_SLIDER.clamp(1e-9) == pytest.approx(1e-8) and W1_SLIDER.clamp(0.5) == 1e-2


def test_weights_are_written_as_on_the_sheets():
    from web.controls import format_weight

    assert [format_weight(v) for v in (0.0, 75.0, 180.0, 1e-5, 5e-5, 1e-6)] == [
        "0",
        "75",
        "180",
        "1e-5",
        "5e-5",
        "1e-6",
    ]
    assert float(format_weight(1e-5)) == 1e-5


def test_a_preset_sets_only_the_controller_and_its_tuning():
    from web.lab import LAB_PRESETS

    current = ControlValues(
        controller="MPC2", delta_mm=7.0, plant="hydraulic", trajectory="steps +-50 mm (16 s)"
    )
    pid = LAB_PRESETS["paper-pid"].applied_to(current)
    assert (pid.controller, pid.w4) == ("PID+FSA", 75.0)
    assert (pid.plant, pid.trajectory, pid.delta_mm) == ("hydraulic", current.trajectory, 7.0)
    assert "plant and trajectory kept" in LAB_PRESETS["paper-pid"].summary()
    mpc1 = LAB_PRESETS["paper-mpc1"].applied_to(current)
    assert (mpc1.controller, mpc1.w1, mpc1.plant) == ("MPC1", 1e-5, "hydraulic")
    whole = LAB_PRESETS["paper-pid"].applied_to(current, whole=True)
    assert whole == ControlValues(controller="PID+FSA", w4=75.0)
    assert "plant ideal" in LAB_PRESETS["paper-pid"].summary(whole=True)
