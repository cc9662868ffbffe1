"""Bad configurations fail with a message that names the field."""

import pytest
from pydantic import ValidationError

from ddc_core.config import (
    Mpc1Config,
    PidFsaConfig,
    PlantConfig,
    SimulationConfig,
    SystemConfig,
    TrajectoryConfig,
)
from ddc_core.errors import format_validation_error

BAR = 1e5


def failure(model, **fields) -> str:
    with pytest.raises(ValidationError) as info:
        model(**fields)
    return format_validation_error(info.value)


@pytest.mark.parametrize(
    "model, fields, named",
    [
        (SystemConfig, {"mass_kg": -1.0}, "mass_kg"),
        (SystemConfig, {"stiffness_n_per_m": 0.0}, "stiffness_n_per_m"),
        (SystemConfig, {"bulk_modulus_pa": 1e3}, "bulk_modulus_pa"),
        (
            SystemConfig,
            {"chamber_areas_m2": [0.01, -0.01], "chamber_directions": [1, -1]},
            "chamber_areas_m2.1",
        ),
        (SystemConfig, {"chamber_directions": [1, -1]}, "chamber_directions"),
        (SystemConfig, {"chamber_directions": [1, 0, -1]}, "chamber_directions.1"),
        (SystemConfig, {"line_pressures_pa": [100 * BAR, 20 * BAR]}, "line_pressures_pa"),
        (SystemConfig, {"stroke_limit_m": 0.3}, "stroke_limit_m"),
        (SystemConfig, {"valve_switch_time_s": 0.5}, "valve_switch_time_s"),
        (
            SystemConfig,
            {
                "chamber_areas_m2": [0.01] * 6,
                "chamber_directions": [1] * 6,
                "line_pressures_pa": [1e5, 2e5, 3e5, 4e5, 5e5],
            },
            "chamber_areas_m2",
        ),
        (SystemConfig, {"massa_kg": 1.0}, "massa_kg"),
        (PlantConfig, {"kind": "spring"}, "kind"),
        (PlantConfig, {"step_s": 0.02}, "step_s"),
        (PidFsaConfig, {"w4": -1.0}, "w4"),
        (PidFsaConfig, {"fsa_period_s": 0.0015}, "fsa_period_s"),
        (Mpc1Config, {"horizon_s": 0.55}, "horizon_s"),
        (Mpc1Config, {"horizon_s": 5.1}, "horizon_s"),
        (TrajectoryConfig, {"samples": [(0.5, 0.0), (1.0, 0.0)]}, "samples"),
        (TrajectoryConfig, {"samples": [(0.0, 0.0), (1.0, 0.0), (1.0, 0.1)]}, "samples"),
        (TrajectoryConfig, {"segments": [], "samples": [(0, 0), (1, 0)]}, "samples"),
        (SimulationConfig, {"duration_s": 601.0}, "duration_s"),
        (SimulationConfig, {"duration_s": float("inf")}, "duration_s"),
        (SimulationConfig, {"duration_s": 0.0005}, "duration_s"),
        (SimulationConfig, {"initial_level": 28}, "initial_level"),
        (SimulationConfig, {"initial_level": 0}, "initial_level"),
        (SimulationConfig, {"output_rate_hz": 3000.0}, "output_rate_hz"),
        (SimulationConfig, {"output_rate_hz": 300.0}, "output_rate_hz"),
        (
            SimulationConfig,
            {
                "controller": {"kind": "pid", "sample_time_s": 1.5e-3, "fsa_period_s": 3e-3},
                "plant": {"kind": "ideal"},
            },
            "controller.sample_time_s",
        ),
        (SimulationConfig, {"controller": {"kind": "lqr"}}, "controller"),
        (
            SimulationConfig,
            {"trajectory": {"segments": [{"duration_s": 2, "target_m": 0.3}]}},
            "trajectory",
        ),
    ],
)
def test_bad_field_is_named_in_the_message(model, fields, named):
    message = failure(model, **fields)
    assert named in message, message


def test_range_errors_say_the_allowed_bound_and_the_value():
    message = failure(PidFsaConfig, w4=-1.0)
    assert message.startswith("w4:")
    assert "greater than or equal to 0" in message and "-1.0" in message


def test_consistency_errors_say_what_is_allowed():
    message = failure(SimulationConfig, initial_level=30)
    assert "1..27" in message and "30" in message
    message = failure(SystemConfig, stroke_limit_m=0.3)
    assert "below half_length_m (0.3 m)" in message


def test_defaults_are_the_guide_system():
    config = SimulationConfig()
    s = config.system
    assert (s.mass_kg, s.damping_ns_per_m, s.stiffness_n_per_m) == (660e3, 215e3, 2513e3)
    assert s.line_pressures_pa == [20 * BAR, 100 * BAR, 180 * BAR]
    assert s.level_count == 27
    assert config.plant.resolved_step_s == 1e-3
    assert PlantConfig(kind="hydraulic").resolved_step_s == 2e-4
    # 150 L/min at 5 bar.
    assert s.valve_kv * (5 * BAR) ** 0.5 == pytest.approx(150e-3 / 60, rel=1e-3)
    c = config.controller
    assert (c.kc, c.kp, c.ki, c.kd, c.tau_d_s) == (40e6, 1.0, 1.0, 0.5, 0.064)


def test_configs_round_trip_through_json_and_are_frozen():
    config = SimulationConfig(
        plant=PlantConfig(kind="hydraulic"), controller=PidFsaConfig(w4=75.0), duration_s=5.0
    )
    again = SimulationConfig.model_validate_json(config.model_dump_json())
    assert again == config
    with pytest.raises(ValidationError):
        config.duration_s = 3.0
