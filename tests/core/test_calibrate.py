"""``ddc calibrate``: recovers parameters the project itself used to make the targets."""

from __future__ import annotations

import json

import pytest

from ddc_cli import main
from ddc_core.calibrate import CalibrationTarget, FitParameter, calibrate, leave_one_group_out
from ddc_core.calibrate_cli import parse_fit, parse_weight, read_targets_csv
from ddc_core.config import SimulationConfig
from ddc_core.sweeps import apply_overrides, run_point

BASE = SimulationConfig.model_validate({"plant": {"kind": "ideal"}, "duration_s": 8.0})
TRUTH = {"system.bulk_modulus_pa": 0.7e9, "controller.kc": 30e6}
ROWS = [{"controller.w4": 0.0}, {"controller.w4": 0.0, "controller.kp": 2.0}]


def _run_all(configs):
    return [run_point(c.model_dump_json()) for c in configs]


def test_recovers_known_parameters_from_generated_metrics():
    targets = []
    for row in ROWS:
        m = _run_all([apply_overrides(BASE, row | TRUTH)])[0]["metrics"]
        targets.append(
            CalibrationTarget(row, {"p_used_kw": m["p_used_kw"], "e_mse_mm2": m["e_mse_mm2"]})
        )
    result = calibrate(
        BASE,
        [
            FitParameter("system.bulk_modulus_pa", 0.4e9, 1.6e9),
            FitParameter("controller.kc", 15e6, 80e6),
        ],
        targets,
        _run_all,
        max_evaluations=30,
    )
    # Starts from the defaults (1 GPa, 40e6 N/m: 43 % and 33 % off).
    assert result.start == {"system.bulk_modulus_pa": 1e9, "controller.kc": 40e6}
    assert result.values["system.bulk_modulus_pa"] == pytest.approx(0.7e9, rel=0.1)
    assert result.values["controller.kc"] == pytest.approx(30e6, rel=0.05)
    assert result.cost < 0.1 * result.cost_start
    for row in result.rows:
        for key, target in row["target"].items():
            assert row["fitted"][key] == pytest.approx(target, rel=0.15)


def test_bounds_and_paths_are_checked():
    with pytest.raises(ValueError, match="--fit: expected PATH=LOW:HIGH"):
        parse_fit("system.bulk_modulus_pa=1e9")
    with pytest.raises(ValueError, match="low < high"):
        parse_fit("system.bulk_modulus_pa=2e9:1e9")
    with pytest.raises(ValueError, match="no such field"):
        calibrate(
            BASE,
            [FitParameter("system.nope", 1.0, 2.0)],
            [CalibrationTarget({}, {"p_used_kw": 1.0})],
            _run_all,
        )


def test_cli_reads_targets_and_writes_the_fit(tmp_path, capsys):
    csv_path = tmp_path / "rig.csv"
    csv_path.write_text(
        "controller.w4,duration_s,target.p_used_kw,target.n_shift\n0,2,5.0,40\n75,2,2.0,\n"
    )
    targets = read_targets_csv(csv_path)
    assert targets[1].overrides == {"controller.w4": 75.0, "duration_s": 2.0}
    assert targets[1].metrics == {"p_used_kw": 2.0}  # the empty cell is left out
    broken = tmp_path / "broken.csv"
    broken.write_text("controller.w4,target.p_used_kw\n0,abc\n")
    with pytest.raises(ValueError, match="line 2, target.p_used_kw: expected a number"):
        read_targets_csv(broken)
    out = tmp_path / "fit.json"
    code = main(
        [
            "calibrate",
            "--targets",
            str(csv_path),
            "--fit",
            "system.bulk_modulus_pa=0.5e9:1.5e9",
            "--plant",
            "ideal",
            "--max-evals",
            "2",
            "--workers",
            "1",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    fit = json.loads(out.read_text())
    assert 0.5e9 <= fit["values"]["system.bulk_modulus_pa"] <= 1.5e9
    assert fit["evaluations"] <= 2 and len(fit["rows"]) == 2
    assert "system.bulk_modulus_pa" in capsys.readouterr().out
    bad = main(["calibrate", "--targets", str(csv_path), "--fit", "x=1:0.5"])
    assert bad == 2
    assert "--fit x: bounds need 0 < low < high" in capsys.readouterr().err
    assert (
        main(
            [
                "calibrate",
                "--targets",
                str(csv_path),
                "--fit",
                "system.valve_kv=1e-6:1e-5",
                "--workers",
                "0",
            ]
        )
        == 2
    )
    assert "--workers: must be 1..64, got 0" in capsys.readouterr().err


FOUR = ("p_used_kw", "n_shift", "e_mse_mm2", "e_max_mm")
FAMILIES = [
    {"controller.w4": 0.0},
    {"controller.w4": 0.0, "controller.kp": 2.0},
    {"controller.w4": 50.0},
    {"controller.w4": 50.0, "controller.kp": 2.0},
]


def _four_column_targets():
    summaries = _run_all([apply_overrides(BASE, row | TRUTH) for row in FAMILIES])
    return [
        CalibrationTarget(row, {k: float(s["metrics"][k]) for k in FOUR})
        for row, s in zip(FAMILIES, summaries, strict=True)
    ]


PARAMETERS = [
    FitParameter("system.bulk_modulus_pa", 0.4e9, 1.6e9),
    FitParameter("controller.kc", 15e6, 80e6),
]


def test_fits_all_four_columns_to_convergence_and_says_so():
    targets = _four_column_targets()
    weights = {"e_mse_mm2": 2.0, "e_max_mm": 2.0}
    result = calibrate(BASE, PARAMETERS, targets, _run_all, max_evaluations=60, weights=weights)
    assert result.converged and result.message.startswith("converged")
    assert result.weights == {"p_used_kw": 1.0, "n_shift": 1.0, "e_mse_mm2": 2.0, "e_max_mm": 2.0}
    assert result.values["system.bulk_modulus_pa"] == pytest.approx(0.7e9, rel=0.1)
    assert result.values["controller.kc"] == pytest.approx(30e6, rel=0.05)
    for row in result.rows:
        assert set(row["fitted"]) == set(FOUR)
        for key, target in row["target"].items():
            assert row["fitted"][key] == pytest.approx(target, rel=0.15)
    corr = result.correlation
    assert len(corr) == 2 and corr[0][0] == pytest.approx(1.0) and abs(corr[0][1]) < 1.0
    # A budget too small to converge says so.
    short = calibrate(BASE, PARAMETERS, targets, _run_all, max_evaluations=3)
    assert not short.converged and short.message.startswith("not converged")


def test_leave_one_group_out_predicts_the_group_left_out():
    targets = _four_column_targets()
    folds = leave_one_group_out(
        BASE,
        PARAMETERS,
        targets,
        lambda t: f"W4 = {t.overrides['controller.w4']:g}",
        _run_all,
        max_evaluations=40,
    )
    assert [f["left_out"] for f in folds] == ["W4 = 0", "W4 = 50"]
    for fold in folds:
        # kc sets the errors of every row, so each fold finds it and predicts the errors
        # of the rows it did not see; beta shows in the energy of the rows fitted only.
        assert fold["values"]["controller.kc"] == pytest.approx(30e6, rel=0.05)
        assert len(fold["held_out_rows"]) == 2
        for row in fold["held_out_rows"]:
            for key in ("e_mse_mm2", "e_max_mm"):
                assert row["fitted"][key] == pytest.approx(row["target"][key], rel=0.1)
        assert fold["held_out_cost_per_row"] > 0 and fold["in_sample_cost_per_row"] >= 0
    with pytest.raises(ValueError, match="--weight"):
        parse_weight("e_mse_mm2=-1")
