"""The in-process tier: FastAPI's TestClient, a real Store file and the real dispatcher,
with an executor whose runs end when the test says so (no worker processes, no sleeps)."""

from __future__ import annotations

import sqlite3
import time

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from ddc_core import SimulationConfig, simulate
from ddc_core.status import RunStatus
from server.app import create_app
from server.fair_queue import FairQueue
from server.settings import Settings
from server.status import ApiStatus, from_core_status
from server.store import Store
from server.worker import RunOutcome
from tests.study.conftest import TINY
from tests.support.fake_executor import ControlledExecutor

KEYS = {"alice": "key-alice-in", "bob": "key-bob-in"}


@pytest.fixture(scope="module")
def real_outcome() -> RunOutcome:
    result = simulate(SimulationConfig(duration_s=0.1))
    return RunOutcome(
        result.status, result.message, result.metrics.model_dump_json(), result.to_npz_bytes()
    )


@pytest.fixture
def app_and_executor(tmp_path):
    keys = tmp_path / "keys.txt"
    keys.write_text("\n".join(KEYS.values()) + "\n")
    executor = ControlledExecutor(slots=1)
    settings = Settings(data_dir=tmp_path / "data", api_keys=keys, max_attempts=2)
    with TestClient(create_app(settings, executor=executor)) as client:
        yield client, executor


def as_(client: TestClient, who: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {KEYS[who]}"}


def wait_status(client, run_id: str, who: str, status: str) -> dict:
    deadline = time.monotonic() + 10
    while True:
        run = client.get(f"/v1/runs/{run_id}", headers=as_(client, who)).json()
        if run["status"] == status:
            return run
        assert time.monotonic() < deadline, run
        time.sleep(0.01)


def test_a_flooding_key_gets_its_share_and_the_other_key_the_next_slot(
    app_and_executor, real_outcome
):
    client, executor = app_and_executor
    flood = client.post(
        "/v1/sweeps",
        headers=as_(client, "alice"),
        json={"base": {"duration_s": 1}, "grid": {"controller.w4": [0, 1, 2]}},
    )
    assert flood.status_code == 202
    first = executor.wait_jobs(1)[0]
    short = client.post("/v1/runs", headers=as_(client, "bob"), json={"duration_s": 1}).json()
    executor.finish(first.run_id, real_outcome)
    assert executor.wait_jobs(2)[1].run_id == short["id"]  # not alice's second point
    assert first.config_json is None and first.overrides == {"controller.w4": 0}


def test_a_lost_worker_requeues_then_fails_the_run(app_and_executor):
    client, executor = app_and_executor
    run = client.post("/v1/runs", headers=as_(client, "alice"), json={"duration_s": 1}).json()
    executor.lose(executor.wait_jobs(1)[0].run_id)
    second = executor.wait_jobs(2)[1]
    assert second.run_id == run["id"] and second.attempt == 2
    executor.lose(run["id"])
    failed = wait_status(client, run["id"], "alice", "failed")
    assert "worker process died on each of 2 attempts" in failed["error"]


def test_stroke_exceeded_is_failed_with_metrics_and_series_kept(app_and_executor, real_outcome):
    client, executor = app_and_executor
    run = client.post("/v1/runs", headers=as_(client, "alice"), json={"duration_s": 1}).json()
    executor.wait_jobs(1)
    left = RunOutcome(
        RunStatus.STROKE_EXCEEDED,
        "left the stroke at t = 0.05 s",
        real_outcome.metrics_json,
        real_outcome.npz,
    )
    executor.finish(run["id"], left)
    failed = wait_status(client, run["id"], "alice", "failed")
    assert failed["stroke_exceeded"] and failed["error"] == left.message
    assert failed["metrics"]["simulated_s"] == pytest.approx(0.1)
    csv = client.get(
        f"/v1/runs/{run['id']}/timeseries", headers=as_(client, "alice"), params={"format": "csv"}
    ).text.splitlines()
    assert len(csv) == 1 + 11 and csv[0].startswith("t_s,x_ref_m,x_m")


def test_cancel_reaches_the_executor_for_a_running_run(app_and_executor):
    client, executor = app_and_executor
    run = client.post("/v1/runs", headers=as_(client, "alice"), json={"duration_s": 1}).json()
    executor.wait_jobs(1)
    wait_status(client, run["id"], "alice", "running")
    answer = client.delete(f"/v1/runs/{run['id']}", headers=as_(client, "alice")).json()
    assert answer["cancel_requested"] and executor.cancelled == [run["id"]]


def test_status_mapping_covers_every_final_core_status():
    assert from_core_status(RunStatus.COMPLETED) is ApiStatus.SUCCEEDED
    assert from_core_status(RunStatus.CANCELLED) is ApiStatus.CANCELLED
    assert from_core_status(RunStatus.STROKE_EXCEEDED) is ApiStatus.FAILED
    assert from_core_status(RunStatus.ERROR) is ApiStatus.FAILED
    with pytest.raises(KeyError):
        from_core_status(RunStatus.RUNNING)


def test_a_costly_run_is_refused_naming_the_field_and_the_wall_limit_stated(app_and_executor):
    client, _ = app_and_executor
    big = {
        "system": {
            "chamber_areas_m2": [0.02] * 6,
            "chamber_directions": [1, -1] * 3,
            "line_pressures_pa": [2e6, 8e6, 14e6, 18e6],
        }
    }
    answer = client.post(
        "/v1/runs",
        headers=as_(client, "alice"),
        json={**big, "controller": {"kind": "mpc1"}, "duration_s": 600},
    )
    assert answer.status_code == 422, answer.text
    detail = answer.json()["detail"][0]
    assert detail["loc"] == ["body", "system", "chamber_areas_m2"]
    assert "4096 force levels" in detail["msg"] and detail["ctx"]["limit"] == 300
    accepted = client.post("/v1/runs", headers=as_(client, "alice"), json={"duration_s": 1})
    assert accepted.status_code == 202 and accepted.json()["time_limit_s"] == 300


def test_a_run_past_the_wall_limit_is_stopped_and_ends_timed_out(tmp_path, real_outcome):
    executor = ControlledExecutor(slots=1)
    settings = Settings(data_dir=tmp_path / "data", max_run_seconds=1)
    with TestClient(create_app(settings, executor=executor)) as client:
        run = client.post("/v1/runs", json={"duration_s": 1}).json()
        assert run["time_limit_s"] == 1
        executor.wait_jobs(1)
        deadline = time.monotonic() + 10
        while run["id"] not in executor.cancelled:  # the dispatcher's watch, within ~1 s
            assert time.monotonic() < deadline, "never stopped"
            time.sleep(0.01)
        stopped = RunOutcome(RunStatus.CANCELLED, "cancelled", real_outcome.metrics_json, None)
        executor.finish(run["id"], stopped)
        deadline = time.monotonic() + 10
        while (shown := client.get(f"/v1/runs/{run['id']}").json())["status"] != "timed_out":
            assert time.monotonic() < deadline, shown
            time.sleep(0.01)
        assert "wall-clock limit of 1 s" in shown["error"] and shown["metrics"] is not None


def test_no_key_takes_every_worker_while_another_key_waits(tmp_path, real_outcome):
    executor = ControlledExecutor(slots=3)
    keys = tmp_path / "keys.txt"
    keys.write_text("\n".join(KEYS.values()) + "\n")
    settings = Settings(data_dir=tmp_path / "data", api_keys=keys)
    with TestClient(create_app(settings, executor=executor)) as client:
        flood = [
            client.post("/v1/runs", headers=as_(client, "alice"), json={"duration_s": 1}).json()
            for _ in range(4)
        ]
        executor.wait_jobs(2)
        late = client.post("/v1/runs", headers=as_(client, "bob"), json={"duration_s": 1}).json()
        assert [j.run_id for j in executor.wait_jobs(3)] == [r["id"] for r in flood[:2]] + [
            late["id"]
        ]
        executor.finish(flood[0]["id"], real_outcome)
        assert executor.wait_jobs(4)[3].run_id == flood[2]["id"]


def test_fair_queue_prefers_fewest_running_then_longest_unserved():
    fair = FairQueue()
    assert fair.pick({"a": 1, "b": 5}, {"a": 1}) == ("b", 5)
    assert fair.pick({"a": 1, "b": 6}, {}) == ("a", 1)  # b was served last
    assert fair.pick({"a": 2, "b": 6}, {}) == ("b", 6)


def test_settings_read_the_environment_and_flags_win(monkeypatch):
    monkeypatch.setenv("DDC_WORKERS", "3")
    monkeypatch.setenv("DDC_MAX_RUN_SECONDS", "12.5")
    assert Settings.from_env().workers == 3
    assert Settings.from_env(workers=1).workers == 1
    assert Settings.from_env().max_run_seconds == 12.5


def test_the_dask_connect_timeout_is_read_and_bounded(monkeypatch):
    monkeypatch.setenv("DDC_DASK_CONNECT_TIMEOUT_S", "0.5")
    assert Settings.from_env().dask_connect_timeout_s == 0.5
    monkeypatch.setenv("DDC_DASK_CONNECT_TIMEOUT_S", "0")
    with pytest.raises(ValidationError, match="dask_connect_timeout_s"):
        Settings.from_env()


def test_deleting_a_sweep_cancels_every_point(app_and_executor, real_outcome):
    client, executor = app_and_executor
    sweep = client.post(
        "/v1/sweeps",
        headers=as_(client, "alice"),
        json={"base": {"duration_s": 1}, "grid": {"controller.w4": [0, 1, 2, 3]}},
    ).json()
    running = executor.wait_jobs(1)[0].run_id
    assert client.delete(f"/v1/sweeps/{sweep['id']}", headers=as_(client, "bob")).status_code == 404
    answer = client.delete(f"/v1/sweeps/{sweep['id']}", headers=as_(client, "alice")).json()
    assert answer["counts"]["cancelled"] == 3 and answer["counts"]["running"] == 1
    assert executor.cancelled == [running]
    executor.finish(running, RunOutcome(RunStatus.CANCELLED, "cancelled", None, None))
    shown = wait_status(client, running, "alice", "cancelled")
    assert shown["cancel_requested"] and len(executor.jobs) == 1  # nothing else started


def test_the_storage_quota_refuses_and_deleting_frees_the_bytes(tmp_path, real_outcome):
    executor = ControlledExecutor(slots=1)
    settings = Settings(data_dir=tmp_path / "data", storage_quota_bytes=3_000)
    with TestClient(create_app(settings, executor=executor)) as client:
        first = client.post("/v1/runs", json={"duration_s": 0.1}).json()
        executor.finish(executor.wait_jobs(1)[0].run_id, real_outcome)
        wait_status(client, first["id"], "alice", "succeeded")
        used = client.app.state.store.owner_bytes("anonymous")
        assert used > 3_000  # the config, metrics and series
        refused = client.post("/v1/runs", json={"duration_s": 0.1})
        assert refused.status_code == 507, refused.text
        assert "quota of 3000 bytes" in refused.json()["detail"]
        sweep = client.post("/v1/sweeps", json={"points": [{"controller.w4": 1}]})
        assert sweep.status_code == 507
        study = client.post("/v1/studies", json=TINY)
        assert study.status_code == 507, study.text
        assert client.delete(f"/v1/runs/{first['id']}").status_code == 204
        assert client.app.state.store.owner_bytes("anonymous") == 0
        assert client.get(f"/v1/runs/{first['id']}").status_code == 404
        again = client.post("/v1/runs", json={"duration_s": 0.1})
        assert again.status_code == 202, again.text


def test_a_finished_sweep_is_deleted_with_its_points(app_and_executor, real_outcome):
    client, executor = app_and_executor
    alice = as_(client, "alice")
    sweep = client.post("/v1/sweeps", headers=alice, json={"points": [{"controller.w4": 1}]})
    point = sweep.json()["points"][0]["run_id"]
    executor.finish(executor.wait_jobs(1)[0].run_id, real_outcome)
    wait_status(client, point, "alice", "succeeded")
    assert client.delete(f"/v1/runs/{point}", headers=alice).status_code == 409
    assert client.delete(f"/v1/sweeps/{sweep.json()['id']}", headers=alice).status_code == 204
    assert client.get(f"/v1/runs/{point}", headers=alice).status_code == 404
    assert client.get(f"/v1/sweeps/{sweep.json()['id']}", headers=alice).status_code == 404
    assert client.app.state.store.timeseries_npz(point) is None


def test_retention_deletes_what_finished_before_the_age(app_and_executor, real_outcome):
    client, executor = app_and_executor
    alice = as_(client, "alice")
    run = client.post("/v1/runs", headers=alice, json={"duration_s": 0.1}).json()
    executor.finish(executor.wait_jobs(1)[0].run_id, real_outcome)
    wait_status(client, run["id"], "alice", "succeeded")
    queued = client.post("/v1/runs", headers=alice, json={"duration_s": 0.1}).json()
    store = client.app.state.store
    assert store.delete_finished_before(time.time() - 3600) == 0  # finished just now
    assert store.delete_finished_before(time.time() + 1) == 1
    assert client.get(f"/v1/runs/{run['id']}", headers=alice).status_code == 404
    assert client.get(f"/v1/runs/{queued['id']}", headers=alice).status_code == 200


def test_the_usage_kept_per_key_equals_a_fresh_sum(tmp_path, real_outcome):
    store = Store(tmp_path / "data" / "ddc.sqlite3")
    run, _ = store.create_run("alice", '{"duration_s": 1}')
    claimed = store.claim_next()
    assert claimed is not None and claimed.id == run.id
    store.finish_run(
        run.id, 1, ApiStatus.SUCCEEDED, metrics_json=real_outcome.metrics_json, npz=b"x" * 999
    )
    sweep = store.create_sweep("alice", '{"duration_s": 1}', {"controller.w4": [1, 2]}, [{}, {}])
    store.create_run("bob", "{}")
    kept = {o: store.owner_bytes(o) for o in ("alice", "bob")}
    with sqlite3.connect(tmp_path / "data" / "ddc.sqlite3") as conn:
        conn.execute("DELETE FROM usage")
    assert {o: Store(tmp_path / "data" / "ddc.sqlite3").owner_bytes(o) for o in kept} == kept
    assert kept["alice"] > 999 + len(real_outcome.metrics_json or "")
    store.request_cancel(store.sweep_points(sweep)[0].id)
    store.request_cancel(store.sweep_points(sweep)[1].id)
    assert store.delete_sweep(sweep) and store.delete_run(run.id)
    assert store.owner_bytes("alice") == 0
