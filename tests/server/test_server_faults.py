"""Crashes: the server SIGKILLed with work queued and running; a worker killed mid-run."""

from __future__ import annotations

import os
import signal
import time

import httpx
import psutil
import pytest

from tests.support.server_process import ServerProcess, wait_run

pytestmark = pytest.mark.slow  # real servers killed and restarted

# About 1.5 s of wall time each (hydraulic plant at a 10 us step).
RUN = {
    "duration_s": 30.0,
    "plant": {"kind": "hydraulic", "step_s": 1e-5},
    "trajectory": {"segments": [{"duration_s": 30.0, "target_m": 0.0}]},
}


def worker_pid(run: dict) -> int:
    return int(run["worker"].rsplit(":", 1)[1])


def wait_gone(pid: int, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.1)
    return False


def test_server_sigkill_loses_nothing(tmp_path):
    data = tmp_path / "data"
    server = ServerProcess(data, ["--workers", "1"]).start()
    try:
        with httpx.Client(base_url=server.url, timeout=30) as client:
            # One run in flight at the kill, two short ones queued behind it.
            ids = [
                client.post("/v1/runs", json=body).json()["id"]
                for body in (RUN, {"duration_s": 1.0}, {"duration_s": 1.0})
            ]
            running = wait_run(
                client,
                ids[0],
                until=("running",),
                check=lambda r: r["progress"] > 0.05 and r["worker"],
            )
        server.kill()
        assert wait_gone(worker_pid(running)), "the orphaned worker kept running"
    finally:
        server.kill()
    with ServerProcess(data, ["--workers", "1"]) as again:
        with httpx.Client(base_url=again.url, timeout=30) as client:
            finished = [wait_run(client, run_id, timeout_s=60) for run_id in ids]
            assert [r["status"] for r in finished] == ["succeeded"] * 3
            assert finished[0]["attempt"] == 2  # dispatched before the crash and after it
            assert worker_pid(finished[0]) != worker_pid(running)
            listed = client.get("/v1/runs").json()
            assert listed["count"] == 3 and {r["id"] for r in listed["data"]} == set(ids)


def test_killed_worker_is_retried_then_failed_and_server_keeps_serving(tmp_path):
    env = {"DDC_MAX_ATTEMPTS": "2"}
    with (
        ServerProcess(tmp_path / "data", ["--workers", "1"], env=env) as server,
        httpx.Client(base_url=server.url, timeout=30) as client,
    ):
        retried = client.post("/v1/runs", json=RUN).json()["id"]
        first = wait_run(client, retried, until=("running",), check=lambda r: r["worker"])
        os.kill(worker_pid(first), signal.SIGKILL)
        done = wait_run(client, retried, timeout_s=60)
        assert done["status"] == "succeeded" and done["attempt"] == 2
        assert worker_pid(done) != worker_pid(first)

        doomed = client.post("/v1/runs", json=RUN).json()["id"]
        for attempt in (1, 2):
            run = wait_run(
                client,
                doomed,
                until=("running",),
                check=lambda r, a=attempt: r["attempt"] == a and r["worker"],
            )
            os.kill(worker_pid(run), signal.SIGKILL)
        failed = wait_run(client, doomed, timeout_s=60)
        assert failed["status"] == "failed"
        assert "worker process died on each of 2 attempts" in failed["error"]

        assert client.get("/v1/health").json()["status"] == "ok"
        after = client.post("/v1/runs", json={"duration_s": 1.0}).json()["id"]
        assert wait_run(client, after, timeout_s=60)["status"] == "succeeded"


def test_graceful_stop_requeues_the_running_run(tmp_path):
    data = tmp_path / "data"
    with (
        ServerProcess(data, ["--workers", "1"]) as server,
        httpx.Client(base_url=server.url, timeout=30) as client,
    ):
        run_id = client.post("/v1/runs", json=RUN).json()["id"]
        running = wait_run(client, run_id, until=("running",), check=lambda r: r["worker"])
        server.stop()
        assert server.process.returncode == 143  # 128 + SIGTERM, as shells expect
        assert wait_gone(worker_pid(running), timeout_s=5)
    with (
        ServerProcess(data, ["--workers", "1"]) as again,
        httpx.Client(base_url=again.url, timeout=30) as client,
    ):
        done = wait_run(client, run_id, timeout_s=60)
        assert done["status"] == "succeeded" and done["attempt"] == 2
