"""The study file: draws seeded by their number, paths and values checked."""

import pytest
from pydantic import ValidationError

from ddc_core.study import StudySpec, load_spec
from tests.study.conftest import TINY


def test_a_draw_depends_only_on_the_seed_and_its_number(tiny_spec):
    again = StudySpec.model_validate(TINY | {"draws": 50})
    assert tiny_spec.values(3) == again.values(3)
    assert tiny_spec.noise_seed(3) == again.noise_seed(3)
    assert tiny_spec.values(2) != tiny_spec.values(3)
    other = StudySpec.model_validate(TINY | {"seed": 6})
    assert other.values(3) != tiny_spec.values(3)


def test_every_controller_of_a_draw_gets_the_same_truth_and_noise(tiny_spec):
    configs = [tiny_spec.config(2, label) for label in tiny_spec.controllers]
    assert [c.controller.kind for c in configs] == ["pid", "mpc1", "mpc2"]
    assert configs[0].controller.w4 == 75.0 and configs[2].controller.delta_m == 3e-3
    assert len({c.truth for c in configs}) == 1 and len({c.sensor for c in configs}) == 1
    assert configs[0].truth.mass_kg == tiny_spec.values(2)["truth.mass_kg"]
    assert configs[0].system.mass_kg == 660e3  # the controllers' model stays nominal


def test_normal_draws_are_clipped_to_their_bounds():
    spec = StudySpec.model_validate(
        TINY
        | {
            "draws": 200,
            "parameters": {
                "truth.mass_kg": {"kind": "normal", "mean": 660e3, "std": 1e6, "low": 1e5}
            },
        }
    )
    values = [spec.values(d)["truth.mass_kg"] for d in range(200)]
    assert min(values) == 1e5 and max(values) > 660e3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"parameters": {"truth.mas_kg": {"kind": "uniform", "low": 1, "high": 2}}}, "mas_kg"),
        ({"parameters": {"nothing.x": {"kind": "uniform", "low": 1, "high": 2}}}, "nothing.x"),
        (
            {"parameters": {"truth.mass_kg": {"kind": "uniform", "low": -2, "high": -1}}},
            "truth.mass_kg",
        ),
        ({"parameters": {"truth.mass_kg": {"kind": "uniform", "low": 2, "high": 1}}}, "high"),
        (
            {"parameters": {"controller.w4": {"kind": "uniform", "low": 1, "high": 2}}},
            "controllers",
        ),
        ({"baseline": "LQR"}, "baseline"),
        ({"draws": 0}, "draws"),
    ],
)
def test_a_bad_study_is_refused_naming_the_field(change, message):
    with pytest.raises(ValidationError, match=message):
        StudySpec.model_validate(TINY | change)


def test_a_toml_study_file_loads(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        'draws = 2\n[parameters]\n"truth.dead_volume_m3" = { kind = "uniform", low = 1e-3, '
        "high = 4e-3 }\n"
    )
    spec = load_spec(path)
    assert spec.draws == 2 and spec.base.plant.kind == "hydraulic"
    assert list(spec.controllers) == ["PID+FSA", "MPC1", "MPC2"]


def test_the_overrides_rebuild_every_run_of_the_study(tiny_spec):
    from ddc_core.sweeps import apply_overrides

    base = tiny_spec.sweep_base()
    for draw in range(tiny_spec.draws):
        for label in tiny_spec.controllers:
            built = apply_overrides(base, tiny_spec.overrides(draw, label))
            assert built == tiny_spec.config(draw, label)
