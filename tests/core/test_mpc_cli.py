"""The MPC flags of ``ddc simulate`` and the ``ddc bench`` subcommand."""

import json

import pytest

from ddc_cli import build_parser, main
from ddc_core.cli import config_from_args


def parse(*argv):
    return config_from_args(build_parser().parse_args(["simulate", *argv]))


def test_mpc_flags_reach_the_config():
    c = parse(
        "--controller",
        "mpc1",
        "--w1",
        "1e-5",
        "--w2",
        "300",
        "--th",
        "0.8",
        "--ts",
        "0.2",
        "--solver",
        "de",
    ).controller
    assert (c.kind, c.w1, c.w2, c.horizon_s, c.sample_time_s, c.solver) == (
        "mpc1",
        1e-5,
        300.0,
        0.8,
        0.2,
        "de",
    )
    c = parse("--controller", "mpc2", "--delta-mm", "3").controller
    assert c.kind == "mpc2" and c.delta_m == pytest.approx(3e-3)


def test_simulate_mpc2_prints_solver_stats(capsys):
    code = main(
        [
            "simulate",
            "--controller",
            "mpc2",
            "--delta-mm",
            "2",
            "--th",
            "0.3",
            "--duration",
            "4",
            "--json",
            "--no-progress",
        ]
    )
    summary = json.loads(capsys.readouterr().out)
    assert code == 0
    stats = summary["metrics"]["controller"]
    assert stats["kind"] == "mpc2" and stats["steps"] == 40 and stats["unproven_steps"] == 0
    assert summary["metrics"]["e_max_mm"] < 2.6


def test_bad_mpc_flag_names_the_field(capsys):
    assert main(["simulate", "--controller", "mpc1", "--th", "0.35"]) == 2
    assert "horizon_s" in capsys.readouterr().err


def test_bench_quick_writes_json_and_table(tmp_path, capsys):
    main(["bench", "--quick", "--out", str(tmp_path / "solver_quick.json")])
    report = json.loads((tmp_path / "solver_quick.json").read_text())
    assert {(r["horizon_steps"], r["case"]) for r in report["rows"]} == {
        (n, c)
        for n in (5, 10)
        for c in ("MPC1 W1=0", "MPC1 W1=1e-5", "MPC2 delta=1mm", "MPC2 delta=3mm")
    }
    for row in report["rows"]:
        assert row["all_steps_proven_optimal"] and row["exact_never_worse"]
        assert row["solve_median_s"] <= row["solve_max_s"]
    assert report["hydraulic_mpc2"]["status"] == "completed"
    table = (tmp_path / "solver_quick.md").read_text()
    assert "| 10 | MPC2 delta=3mm |" in table and table in capsys.readouterr().out
