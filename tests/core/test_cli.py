"""The ``ddc`` command line, end to end through a subprocess and in-process."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ddc_cli import main
from ddc_core.config import PidFsaConfig, PlantConfig, SimulationConfig
from ddc_core.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "ddc_cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout_s)


def test_simulate_prints_json_and_writes_csv_and_png(tmp_path):
    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    done = run_cli("simulate", "--controller", "pid", "--plant", "hydraulic", "--w4", "75",
                   "--json", "--csv", str(csv_path), "--plot", str(png_path))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["status"] == "completed"
    metrics = summary["metrics"]
    for key in ("e_mse_mm2", "e_rms_mm", "e_max_mm", "p_used_kw", "n_shift", "energy"):
        assert key in metrics
    # The same run through the library gives the same numbers (the run is deterministic).
    lib = simulate(SimulationConfig(plant=PlantConfig(kind="hydraulic"),
                                    controller=PidFsaConfig(w4=75.0))).metrics
    assert metrics["e_mse_mm2"] == lib.e_mse_mm2
    assert metrics["p_used_kw"] == lib.p_used_kw
    assert metrics["n_shift"] == lib.n_shift
    with open(csv_path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["t_s", "x_ref_m", "x_m", "v_m_s", "level", "force_n", "p1_pa", "p2_pa",
                       "p3_pa", "power1_w", "power2_w", "power3_w", "power_w"]
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (3801, 13)  # 38 s at 100 Hz, plus t = 0
    assert table[-1, 0] == pytest.approx(38.0)
    assert np.max(np.abs(table[:, 1] - table[:, 2])) * 1e3 == pytest.approx(
        metrics["e_max_mm"], rel=0.05)
    png = png_path.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_bad_value_exits_2_and_names_the_field():
    done = run_cli("simulate", "--w4", "-5", "--json")
    assert done.returncode == 2
    assert "w4" in done.stderr and "greater than or equal to 0" in done.stderr
    assert done.stdout == ""


@pytest.mark.parametrize("argv, named", [
    (["simulate", "--plant-step", "0.02"], "plant.step_s"),
    (["simulate", "--duration", "700"], "duration_s"),
    (["simulate", "--pid-ts", "0.0015"], "fsa_period_s"),
    (["simulate", "--controller", "mpc1", "--kc", "5"], "--kc"),
    (["simulate", "--trajectory", "/nonexistent/ref.csv"], "--trajectory"),
])
def test_bad_input_in_process_exits_2_and_names_it(argv, named, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and named in err, err


def test_trajectory_csv_out_of_stroke_is_refused(tmp_path, capsys):
    path = tmp_path / "far.csv"
    path.write_text("0,0\n2,0.2\n4,0.3\n")
    assert main(["simulate", "--trajectory", str(path)]) == 2
    assert "leaves the stroke" in capsys.readouterr().err


def test_text_summary_of_a_csv_trajectory_run(tmp_path, capsys):
    path = tmp_path / "ref.csv"
    path.write_text("t_s,x_m\n0,0\n2,0.05\n3,0.05\n")
    assert main(["simulate", "--trajectory", str(path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("completed: simulated 3 s") and "e_rms" in out and "P_used" in out
