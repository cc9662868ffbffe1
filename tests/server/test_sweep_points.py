"""Sweep points checked against the base validated once give what full validation gives."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from ddc_core import SimulationConfig
from ddc_core.sweeps import apply_overrides
from server.sweep_points import PointChecker, reads_trajectory

BASE = SimulationConfig.model_validate(
    {"trajectory": {"samples": [[i * 0.01, 0.0005 * (i % 7)] for i in range(500)]}}
)
POINTS = [
    {"controller.w4": 75.0},
    {"controller.kind": "mpc1", "controller.w1": 1e-5},
    {"plant.kind": "hydraulic"},
    {"duration_s": 2.0, "output_rate_hz": 50.0},
    {"system.stroke_limit_m": 0.1},
    {"trajectory.max_velocity_m_s": 0.4},
    {"initial_level": 27},
]
BAD = [
    {"controller.w4": -1.0},
    {"initial_level": 28},
    {"system.stroke_limit_m": 0.001},  # the trajectory leaves it
    {"controller.sample_time_s": 0.0015},
    {"plant.nope": 1},
    {"trajectory.max_velocity_m_s": 0.2},
]


@pytest.mark.parametrize("overrides", POINTS)
def test_a_point_is_the_config_full_validation_makes(overrides):
    assert PointChecker(BASE).config(overrides) == apply_overrides(BASE, overrides)


@pytest.mark.parametrize("overrides", BAD)
def test_a_bad_point_fails_as_full_validation_fails(overrides):
    with pytest.raises((ValidationError, ValueError)) as full:
        apply_overrides(BASE, overrides)
    with pytest.raises(type(full.value)) as light:
        PointChecker(BASE).config(overrides)
    assert str(light.value) == str(full.value)


def test_only_trajectory_and_stroke_overrides_take_the_full_path():
    assert reads_trajectory({"trajectory.samples": []}) and reads_trajectory({"system": {}})
    assert reads_trajectory({"system.stroke_limit_m": 0.2})
    assert not reads_trajectory({"system.mass_kg": 1.0, "controller.w4": 2.0})
