"""User errors of the output paths end in one line and exit 2, before any long work starts."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ddc_core.cli import _check_output_file
from ddc_core.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
UNWRITABLE = Path("/sys")  # refuses new files even to root (a chmod'ed folder would not)

# A run that takes minutes (DE solver on the whole trajectory): were the path checked after
# the simulation, the command would outlive the subprocess timeout.
LONG_RUN = ["simulate", "--controller", "mpc1", "--solver", "de"]


def ddc(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ddc_cli", *args],
        capture_output=True,
        text=True,
        timeout=90,
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def one_line_exit_2(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for word in words:
        assert word in lines[0], lines[0]


needs_read_only_sys = pytest.mark.skipif(not UNWRITABLE.is_dir(), reason="needs Linux's /sys")


def test_reproduce_out_below_a_file(tmp_path):
    (tmp_path / "run.csv").write_text("t_s,x_m\n")
    result = ddc("reproduce", "--quick", "--out", "run.csv/sub", cwd=tmp_path)
    one_line_exit_2(result, "--out run.csv/sub", "run.csv is a file, not a folder")


@needs_read_only_sys
def test_reproduce_out_in_an_unwritable_place(tmp_path):
    result = ddc("reproduce", "--quick", "--out", str(UNWRITABLE / "ddc-report"), cwd=tmp_path)
    one_line_exit_2(result, f"--out {UNWRITABLE / 'ddc-report'}", "cannot create folder")


@needs_read_only_sys
@pytest.mark.parametrize("flag, name", [("--plot", "run.png"), ("--csv", "run.csv")])
def test_simulate_output_in_an_unwritable_place_is_refused_before_the_run(tmp_path, flag, name):
    target = UNWRITABLE / name
    result = ddc(*LONG_RUN, flag, str(target), cwd=tmp_path)
    one_line_exit_2(result, f"{flag} {target}", "cannot write it")
    assert result.stdout == ""


def test_bench_out_creates_its_folder_like_reproduce(tmp_path):
    out = tmp_path / "new" / "deeper" / "solver.json"
    _check_output_file("--out", out, {".json"}, create_folder=True)
    assert out.parent.is_dir() and not out.exists()
    (tmp_path / "taken").write_text("")
    with pytest.raises(InputError, match="taken is a file, not a folder"):
        _check_output_file("--out", tmp_path / "taken" / "x.json", {".json"}, create_folder=True)


def test_time_budget_is_range_checked_and_reaches_the_mpc(tmp_path):
    from ddc_cli import build_parser
    from ddc_core.cli import config_from_args

    parse = build_parser().parse_args
    config = config_from_args(parse(["simulate", "--controller", "mpc1", "--time-budget", "0.02"]))
    assert config.controller.time_budget_s == 0.02
    with pytest.raises(InputError, match=r"--time-budget: must be > 0 and <= 60 s, got -1"):
        config_from_args(parse(["simulate", "--controller", "mpc2", "--time-budget", "-1"]))
    with pytest.raises(InputError, match="--time-budget: not a parameter of --controller pid"):
        config_from_args(parse(["simulate", "--time-budget", "0.02"]))


def test_version_is_the_package_version(tmp_path):
    from importlib.metadata import version

    result = ddc("--version", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"ddc {version('ddc')}"


def test_bench_documents_its_exit_codes_and_no_fail(tmp_path):
    result = ddc("bench", "--help", cwd=tmp_path)
    text = " ".join(result.stdout.split())
    assert "exit status: 0 every timing target met; 1 a target missed" in text
    assert "--no-fail" in text


@pytest.mark.slow
def test_bench_no_fail_measures_into_a_new_folder(tmp_path):
    out = tmp_path / "new" / "solver.json"
    result = ddc("bench", "--quick", "--no-fail", "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert out.is_file() and out.with_suffix(".md").is_file()


def test_serve_refuses_a_keyless_non_loopback_bind(tmp_path):
    result = ddc("serve", "--host", "0.0.0.0", "--data-dir", str(tmp_path / "d"), cwd=tmp_path)
    one_line_exit_2(result, "--host 0.0.0.0", "without API keys", "DDC_API_KEYS", "--allow-keyless")
    assert not (tmp_path / "d").exists()  # refused before the store was touched
