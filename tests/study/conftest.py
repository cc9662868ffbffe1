"""Tiny studies for the study tests: the ideal plant, seconds-long runs, few draws."""

from __future__ import annotations

import json

import pytest

TINY = {
    "name": "tiny",
    "draws": 4,
    "seed": 5,
    "base": {
        "duration_s": 1.0,
        "output_rate_hz": 100.0,
        "sensor": {
            "position_noise_m": 5e-5,
            "position_resolution_m": 1e-6,
            "velocity": "estimated",
        },
    },
    "parameters": {
        "truth.mass_kg": {"kind": "uniform", "low": 528e3, "high": 792e3},
        "truth.stiffness_n_per_m": {"kind": "normal", "mean": 2513e3, "std": 2e5, "low": 2e6},
    },
}


@pytest.fixture
def tiny_spec():
    from ddc_core.study import StudySpec

    return StudySpec.model_validate(TINY)


@pytest.fixture
def tiny_file(tmp_path):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY))
    return path


def numbers(store_rows):
    """The stored figures of every run, without what depends on the machine (wall time)."""
    return {
        (draw, controller): {k: v for k, v in result.items() if k != "wall_time_s"}
        for draw, controller, _, result in store_rows
    }
