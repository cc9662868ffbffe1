"""Running a study: the same numbers on any executor, resumable, cancellable, reported."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ddc_core.config import SimulationConfig
from ddc_core.simulation import simulate
from ddc_core.study import StudySpec, StudyStore, run_study
from ddc_core.study.cli import study_executor
from ddc_core.study.report import headline, study_table, write_report
from tests.study.conftest import TINY, numbers

ROOT = Path(__file__).resolve().parents[2]


def _run(spec, folder, executor_spec="local", workers=2, **kw):
    with study_executor(executor_spec, workers) as executor:
        return run_study(spec, folder, executor, **kw)


def _rows(spec, folder):
    store = StudyStore(folder, spec)
    try:
        return store.rows()
    finally:
        store.close()


def test_a_study_stores_every_run_and_a_rerun_runs_nothing(tiny_spec, tmp_path):
    seen = []
    first = _run(tiny_spec, tmp_path, progress=lambda done, total: seen.append((done, total)))
    assert (first.total, first.skipped, first.ran, first.complete) == (12, 0, 12, True)
    assert seen[0] == (0, 12) and seen[-1] == (12, 12)
    again = _run(tiny_spec, tmp_path)
    assert (again.skipped, again.ran) == (12, 0)
    one_worker = _run(tiny_spec, tmp_path / "one", workers=1)
    assert one_worker.ran == 12
    assert numbers(_rows(tiny_spec, tmp_path)) == numbers(_rows(tiny_spec, tmp_path / "one"))


def test_another_study_in_the_same_folder_is_refused(tiny_spec, tmp_path):
    StudyStore(tmp_path, tiny_spec).close()
    with pytest.raises(ValueError, match="holds another study"):
        StudyStore(tmp_path, StudySpec.model_validate(TINY | {"seed": 9}))


def test_a_stopped_study_keeps_what_finished_and_resumes(tiny_spec, tmp_path):
    stopped = _run(tiny_spec, tmp_path, workers=1, in_flight=2, should_stop=lambda: True)
    assert stopped.cancelled and not stopped.complete and 1 <= stopped.ran <= 2
    rest = _run(tiny_spec, tmp_path)
    assert rest.skipped == stopped.ran and rest.ran == 12 - stopped.ran


def test_the_report_and_its_worst_draws_rerun_exactly(tiny_spec, tmp_path):
    _run(tiny_spec, tmp_path)
    report = write_report(tiny_spec, tmp_path).read_text()
    for name in ("runs.csv", "distributions.png", "ratio_vs_parameters.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert len((tmp_path / "runs.csv").read_text().splitlines()) == 13
    store = StudyStore(tmp_path, tiny_spec)
    table = study_table(tiny_spec, store)
    stored = {(d, c): r for d, c, _, r in store.rows()}
    store.close()
    h = headline(tiny_spec, table, "MPC2")
    assert h["draws"] == 4 and 0 <= h["x"] <= 1
    assert "MPC2" in report and "energy_ratio" in report
    worst = sorted((tmp_path / "worst").glob("*.json"))
    assert worst
    for path in worst[:2]:
        draw = int(path.name[4:9])
        config = SimulationConfig.model_validate_json(path.read_text())
        label = next(c for c in tiny_spec.controllers if c.replace("+", "") in path.name)
        assert simulate(config).metrics.p_used_kw == stored[(draw, label)]["p_used_kw"]


def test_the_cli_refuses_a_bad_study_file_naming_the_field(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(TINY | {"draws": -1}))
    done = subprocess.run(
        [sys.executable, "-m", "ddc_cli", "study", str(path), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert done.returncode == 2 and "draws" in done.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_study_killed_mid_way_resumes_losing_and_repeating_nothing(tmp_path):
    spec, command, env, out = _six_draw_study(tmp_path)
    process = _start_until(
        [*command, "--workers", "1", "--no-report"], env, out, rows=3, start_new_session=True
    )
    try:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    before = _rows(spec, out)
    assert 3 <= len(before) < 18
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{18 - len(before)} runs now, {len(before)} stored before, of 18" in done.stdout
    after = _rows(spec, out)
    assert len(after) == 18
    kept = {(d, c): (s, r) for d, c, s, r in after}
    for d, c, s, r in before:  # what was stored stays, from its first session
        assert kept[(d, c)] == (s, r)
    reference = tmp_path / "reference"
    _run(spec, reference)
    assert numbers(after) == numbers(_rows(spec, reference))


def _six_draw_study(folder: Path) -> tuple[StudySpec, list[str], dict[str, str], Path]:
    """A six-draw study file in ``folder``: its spec, the ``ddc study`` command line, its
    environment and its output folder."""
    spec_data = TINY | {"draws": 6, "base": TINY["base"] | {"duration_s": 3.0}}
    path = folder / "study.json"
    path.write_text(json.dumps(spec_data))
    out = folder / "out"
    command = [sys.executable, "-m", "ddc_cli", "study", str(path), "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return StudySpec.model_validate(spec_data), command, env, out


def _start_until(command, env, out: Path, rows: int, **popen) -> subprocess.Popen:
    """Start ``command`` and return once its store holds ``rows`` runs (it still running)."""
    process = subprocess.Popen(command, env=env, **popen)
    end = time.monotonic() + 180
    while time.monotonic() < end and process.poll() is None:
        if (out / "study.sqlite").exists() and _count(out) >= rows:
            break
        time.sleep(0.05)
    if process.poll() is not None:
        raise AssertionError("the study ended before it could be stopped")
    return process


def _count(folder: Path) -> int:
    with sqlite3.connect(folder / "study.sqlite", timeout=5) as db:
        try:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        except sqlite3.OperationalError:  # the table is not made yet
            return 0


@pytest.mark.dask
def test_the_same_numbers_on_a_real_dask_scheduler_with_two_workers(tiny_spec, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        address = "dask://" + cluster.scheduler_address.removeprefix("tcp://")
        on_dask = _run(tiny_spec, tmp_path / "dask", executor_spec=address)
        with distributed.Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
    assert on_dask.ran == 12
    _run(tiny_spec, tmp_path / "local")
    assert numbers(_rows(tiny_spec, tmp_path / "dask")) == numbers(
        _rows(tiny_spec, tmp_path / "local")
    )


@pytest.mark.slow
def test_ctrl_c_stops_after_the_runs_in_flight_and_the_rerun_finishes(tmp_path):
    _, command, env, out = _six_draw_study(tmp_path)
    process = _start_until(
        [*command, "--workers", "1"],
        env,
        out,
        rows=1,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, stderr
    assert "stopped: run the same command again to resume" in stderr
    assert "runs k/" not in stderr and "runs " in stderr  # progress was shown
    stored = _count(out)
    assert 1 <= stored < 18
    assert not (out / "report.md").exists()
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{18 - stored} runs now, {stored} stored before, of 18" in done.stdout
    assert (out / "report.md").exists()
