"""The ``ddc`` command line, end to end through a subprocess and in-process."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ddc_core.simulation
import ddc_core.warmup
from ddc_cli import build_parser, main
from ddc_core.cli import config_from_args, reach_warnings
from ddc_core.config import PidFsaConfig, PlantConfig, SimulationConfig
from ddc_core.simulation import simulate

ROOT = Path(__file__).resolve().parents[2]


def run_cli(*args: str, cwd: Path = ROOT, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "ddc_cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def test_simulate_prints_json_and_writes_csv_and_png(tmp_path):
    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    done = run_cli(
        "simulate",
        "--controller",
        "pid",
        "--plant",
        "hydraulic",
        "--w4",
        "75",
        "--json",
        "--csv",
        str(csv_path),
        "--plot",
        str(png_path),
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["status"] == "completed" and summary["warnings"] == []
    metrics = summary["metrics"]
    for key in ("e_mse_mm2", "e_rms_mm", "e_max_mm", "p_used_kw", "n_shift", "energy"):
        assert key in metrics
    # The same run through the library gives the same numbers (the run is deterministic).
    config = SimulationConfig(plant=PlantConfig(kind="hydraulic"), controller=PidFsaConfig(w4=75.0))
    assert summary["config"] == config.model_dump(mode="json")
    lib = simulate(config).metrics
    assert metrics["e_mse_mm2"] == lib.e_mse_mm2
    assert metrics["p_used_kw"] == lib.p_used_kw
    assert metrics["n_shift"] == lib.n_shift
    with open(csv_path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == [
        "t_s",
        "x_ref_m",
        "x_m",
        "v_m_s",
        "level",
        "force_n",
        "p1_pa",
        "p2_pa",
        "p3_pa",
        "power1_w",
        "power2_w",
        "power3_w",
        "power_w",
    ]
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (3801, 13)  # 38 s at 100 Hz, plus t = 0
    assert table[-1, 0] == pytest.approx(38.0)
    assert np.max(np.abs(table[:, 1] - table[:, 2])) * 1e3 == pytest.approx(
        metrics["e_max_mm"], rel=0.05
    )
    png = png_path.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_json_output_reruns_as_config_and_flags_override_it(tmp_path, capsys):
    argv = [
        "simulate",
        "--controller",
        "mpc2",
        "--delta-mm",
        "2",
        "--th",
        "0.3",
        "--duration",
        "3",
        "--json",
        "--no-progress",
    ]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    saved = tmp_path / "run.json"
    saved.write_text(json.dumps(first))
    assert main(["simulate", "--config", str(saved), "--json", "--no-progress"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["config"] == first["config"]
    assert again["config"]["controller"]["delta_m"] == pytest.approx(2e-3)
    for key in ("e_mse_mm2", "e_max_mm", "p_used_kw", "n_shift"):
        assert again["metrics"][key] == first["metrics"][key]
    # A bare config file works too, and flags on top change only what they name.
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(first["config"]))
    args = build_parser().parse_args(["simulate", "--config", str(bare), "--delta-mm", "4"])
    config = config_from_args(args)
    assert config.controller.delta_m == pytest.approx(4e-3)
    assert config.controller.horizon_s == 0.3 and config.duration_s == 3.0
    args = build_parser().parse_args(["simulate", "--config", str(bare), "--controller", "pid"])
    assert config_from_args(args).controller == PidFsaConfig()


@pytest.fixture
def files(tmp_path):
    """A folder of input files, a file where a folder is expected, and a ready trajectory."""
    (tmp_path / "taken.txt").write_text("a file\n")
    (tmp_path / "ok.csv").write_text("t_s,x_m\n0,0\n2,0.05\n3,0.05\n")
    bad_csv = {
        "first_row.csv": "0,abc\n1,0\n2,0\n",
        "extra_column.csv": "t_s,x_m\n0,0\n1,0.01,7\n",
        "wide_header.csv": "t_s,x_m,v_m_s\n0,0,0\n1,0,0\n",
        "descending.csv": "# made by hand\nt_s,x_m\n0,0\n2,0\n1,0\n",
        "late_start.csv": "t_s,x_m\n0.5,0\n1,0\n",
        "not_finite.csv": "t_s,x_m\n0,0\n1,nan\n",
        "beyond_stroke.csv": "0,0\n2,0.1\n4,0.3\n",
        "too_fast.csv": "0,0\n0.1,0.1\n",
        "one_row.csv": "t_s,x_m\n0,0\n",
    }
    for name, text in bad_csv.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "binary.csv").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    (tmp_path / "broken.json").write_text('{"controller": {"kind": "pid",\n "w4": }')
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "bad_field.json").write_text('{"controller": {"kind": "pid", "w4": -1}}')
    return tmp_path


@pytest.fixture
def no_run(monkeypatch):
    """Make any simulation or kernel compilation fail: input errors come before them."""

    def refuse(*args, **kwargs):
        raise AssertionError("the run started before the input was checked")

    monkeypatch.setattr(ddc_core.simulation, "simulate", refuse)
    monkeypatch.setattr(ddc_core.warmup, "warm", refuse)


USER_ERRORS = [
    (["simulate", "--plot", "{d}/missing/run.png"], "--plot", "folder"),
    (["simulate", "--plot", "{d}/run.txt"], "--plot", "unsupported extension ('.txt')"),
    (["simulate", "--plot", "{d}"], "--plot", "is a folder"),
    (["simulate", "--csv", "{d}/missing/run.csv"], "--csv", "does not exist"),
    (["simulate", "--csv", "{d}/run.png"], "--csv", "use .csv"),
    (
        ["simulate", "--controller", "mpc2", "--delta-mm", "-3"],
        "--delta-mm",
        "must be > 0 and <= 500 mm, got -3",
    ),
    (["simulate", "--w4", "-5"], "--w4", ">= 0 and <= 1e+06 N/J, got -5"),
    (["simulate", "--kc", "nan"], "--kc", "got nan"),
    (["simulate", "--plant-step", "0.02"], "--plant-step", "<= 0.01 s, got 0.02"),
    (["simulate", "--duration", "700"], "--duration", "<= 600 s, got 700"),
    (["simulate", "--output-rate", "0"], "--output-rate", "> 0 and <= 1000 Hz"),
    (["simulate", "--controller", "mpc1", "--kc", "5"], "--kc", "not a parameter"),
    (["simulate", "--solver", "de"], "--solver", "not a parameter of --controller pid"),
    (["simulate", "--pid-ts", "0.0015"], "fsa_period_s", "whole multiple"),
    (["simulate", "--trajectory", "{d}/nonexistent.csv"], "--trajectory", "no such file"),
    (
        ["simulate", "--trajectory", "{d}/first_row.csv"],
        "--trajectory {d}/first_row.csv:1:",
        "x_m 'abc' is not a number",
    ),
    (
        ["simulate", "--trajectory", "{d}/extra_column.csv"],
        "extra_column.csv:3:",
        "expected 2 columns (t_s,x_m), the row has 3",
    ),
    (["simulate", "--trajectory", "{d}/wide_header.csv"], "wide_header.csv:1:", "the header has 3"),
    (
        ["simulate", "--trajectory", "{d}/descending.csv"],
        "descending.csv:5:",
        "t_s must increase, got 1 after 2",
    ),
    (
        ["simulate", "--trajectory", "{d}/late_start.csv"],
        "late_start.csv:2:",
        "the first t_s must be 0, got 0.5",
    ),
    (
        ["simulate", "--trajectory", "{d}/not_finite.csv"],
        "not_finite.csv:3:",
        "x_m 'nan' is not finite",
    ),
    (
        ["simulate", "--trajectory", "{d}/beyond_stroke.csv"],
        "beyond_stroke.csv:3:",
        "x_m 0.3 leaves the stroke (abs(x_m) <= 0.25 m)",
    ),
    (
        ["simulate", "--trajectory", "{d}/too_fast.csv"],
        "too_fast.csv:2:",
        "speed 1 m/s from the row before exceeds max_velocity_m_s (0.5 m/s)",
    ),
    (
        ["simulate", "--trajectory", "{d}/one_row.csv"],
        "one_row.csv:",
        "needs at least 2 rows of t_s,x_m, found 1",
    ),
    (["simulate", "--trajectory", "{d}/binary.csv"], "binary.csv:", "not a readable CSV"),
    (["simulate", "--config", "{d}/nonexistent.json"], "--config", "no such file"),
    (["simulate", "--config", "{d}/broken.json"], "--config {d}/broken.json:2:", "not JSON"),
    (["simulate", "--config", "{d}/list.json"], "--config", "expected a JSON object"),
    (["simulate", "--config", "{d}/bad_field.json"], "controller.w4", "greater than or equal"),
    (["reproduce", "--out", "{d}/report", "--workers", "0"], "--workers", "must be 1..64, got 0"),
    (["reproduce", "--out", "{d}/taken.txt"], "--out {d}/taken.txt", "is a file"),
    (["bench", "--out", "{d}/taken.txt"], "--out {d}/taken.txt", "unsupported extension"),
    (["bench", "--out", "{d}"], "--out {d}", "is a folder"),
]


@pytest.mark.parametrize(
    "argv, named, says", USER_ERRORS, ids=[" ".join(a[:3]) for a, _, _ in USER_ERRORS]
)
def test_user_error_exits_2_with_one_line_naming_it(argv, named, says, files, no_run, capsys):
    d = str(files)
    assert main([arg.format(d=d) for arg in argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("error: ") and named.format(d=d) in err and says in err, err


def test_user_errors_reach_the_shell_as_one_line_without_traceback(files):
    for argv in (
        ["simulate", "--controller", "mpc2", "--delta-mm", "-3"],
        ["simulate", "--trajectory", str(files / "extra_column.csv")],
        ["simulate", "--plot", str(files / "missing" / "x.png")],
        ["reproduce", "--out", str(files / "taken.txt")],
    ):
        done = run_cli(*argv, cwd=files)
        assert done.returncode == 2 and done.stdout == "", done.stderr
        assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr
        assert "Traceback" not in done.stderr


def test_comments_before_the_header_and_a_csv_trajectory_run(files, capsys):
    path = files / "commented.csv"
    path.write_text(
        "# reference for the lab\n# t in s, x in m\nt_s,x_m\n0,0\n2,0.05\n# the hold\n3,0.05\n"
    )
    assert main(["simulate", "--trajectory", str(path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("completed: simulated 3 s") and "e_rms" in out and "P_used" in out


def test_a_reference_the_drive_cannot_hold_warns(files, capsys):
    path = files / "far.csv"
    path.write_text("t_s,x_m\n0,0\n4,0.2\n8,0.2\n")  # within the stroke, beyond F_max / K
    assert main(["simulate", "--trajectory", str(path), "--json", "--no-progress"]) == 0
    out, err = capsys.readouterr()
    warning = (
        "the reference reaches +200.0 mm at t = 4 s, beyond the largest force's rest "
        "position +151.7 mm (F/K)"
    )
    assert f"warning: {warning}" in err
    summary = json.loads(out)
    assert summary["status"] == "completed" and summary["metrics"]["e_max_mm"] > 40
    assert len(summary["warnings"]) == 1 and warning in summary["warnings"][0]


def test_reach_warnings_follow_the_run_length():
    away = {
        "start_m": 0.0,
        "segments": [{"duration_s": 4, "target_m": 0.0}, {"duration_s": 5, "target_m": -0.14}],
    }
    assert reach_warnings(SimulationConfig(trajectory=away, duration_s=4.0)) == []
    [warning] = reach_warnings(SimulationConfig(trajectory=away))
    assert "-140.0 mm at t = 9 s" in warning and "least force's rest position -131.0 mm" in warning
    assert reach_warnings(SimulationConfig()) == []  # the default chain stays within +-0.10 m


def help_text(command: str, capsys) -> str:
    with pytest.raises(SystemExit) as exit:
        main([command, "--help"])
    assert exit.value.code == 0
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    "command, shown",
    [
        (
            "simulate",
            [
                "--delta-mm DELTA_MM MPC2 tracking bound delta (default 3 mm)",
                "(default 0.064 s)",
                "(default 100 Hz)",
                "(default 4e+07 N/m)",
            ],
        ),
        ("reproduce", ["1..64"]),
        ("bench", ["JSON file, Markdown written beside it"]),
        ("warmup", ["Compile every numba kernel", "ideal plant + PID+FSA", "MPC exact solver"]),
        ("serve", ["DDC_PORT, default 8000"]),
        ("dashboard", ["(default 8080)"]),
    ],
)
def test_help_shows_defaults_without_markup(command, shown, capsys):
    text = help_text(command, capsys)
    for item in shown:
        assert item in text, text
    assert "``" not in text and "(default: None)" not in text
