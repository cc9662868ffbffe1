"""The Dask executor: a real LocalCluster, and a real scheduler and worker as processes."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import httpx
import pytest

from tests.support.server_process import ServerProcess, free_port, wait_run

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.dask

FINAL = ("succeeded", "failed", "cancelled", "timed_out")

# One DE solve priced at about a minute of CPU: no step boundary for a long while.
LONG_SOLVE = {
    "controller": {"kind": "mpc1", "solver": "de", "de_maxiter": 10000, "de_popsize": 100},
    "duration_s": 0.2,
}
LONG = {
    "duration_s": 600.0,
    "plant": {"kind": "hydraulic", "step_s": 1e-5},
    "trajectory": {"segments": [{"duration_s": 600.0, "target_m": 0.0}]},
}


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as local:
        yield local


def test_sweep_progress_and_cancel_through_dask(cluster, tmp_path):
    address = cluster.scheduler_address.removeprefix("tcp://")
    workers = set(cluster.scheduler_info["workers"])
    with (
        ServerProcess(tmp_path / "data", ["--executor", f"dask://{address}"]) as server,
        httpx.Client(base_url=server.url, timeout=30) as client,
    ):
        assert client.get("/v1/health").json()["executor"] == f"dask://{address}"
        sweep = client.post(
            "/v1/sweeps",
            json={
                "base": {"duration_s": 2.0},
                "grid": {"controller.w4": [0.0, 100.0], "plant.kind": ["ideal", "hydraulic"]},
            },
        )
        assert sweep.status_code == 202, sweep.text
        for point in sweep.json()["points"]:
            run = wait_run(client, point["run_id"], timeout_s=90)
            assert run["status"] == "succeeded", run
            assert run["worker"] in workers
        table = client.get(f"/v1/sweeps/{sweep.json()['id']}").json()
        assert table["finished"] == 4 and table["pareto_front"]

        long_run = client.post("/v1/runs", json=LONG).json()["id"]
        moving = wait_run(
            client, long_run, until=("running",), check=lambda r: 0 < r["progress"] < 1
        )
        assert moving["worker"] in workers  # progress came back from the Dask worker
        client.delete(f"/v1/runs/{long_run}")
        stopped = wait_run(client, long_run, timeout_s=15)
        assert stopped["status"] == "cancelled"
        assert stopped["metrics"]["simulated_s"] < 600


def test_the_per_key_cap_and_the_wall_limit_hold_on_dask(cluster, tmp_path):
    """Two Dask workers, two keys: A floods with long runs yet holds one worker, B's
    short run starts beside it, and A's runs end ``timed_out`` at the wall limit, a run
    inside one long solve too (the solve is cut short: a Dask worker is never killed)."""
    address = cluster.scheduler_address.removeprefix("tcp://")
    keys = tmp_path / "keys.txt"
    keys.write_text("key-a-dask\nkey-b-dask\n")
    env = {"DDC_API_KEYS": str(keys), "DDC_MAX_RUN_SECONDS": "4"}
    with ServerProcess(tmp_path / "data", ["--executor", f"dask://{address}"], env=env) as server:
        a, b = (
            httpx.Client(base_url=server.url, timeout=30, headers={"Authorization": f"Bearer {k}"})
            for k in ("key-a-dask", "key-b-dask")
        )
        with a, b:
            flood = [a.post("/v1/runs", json=LONG).json()["id"] for _ in range(3)]
            wait_run(a, flood[0], until=("running",), check=lambda r: r["worker"], timeout_s=60)
            short = b.post("/v1/runs", json={"duration_s": 0.5}).json()["id"]
            started = wait_run(
                b, short, until=("running", "succeeded"), check=lambda r: r["worker"]
            )
            assert a.get("/v1/runs", params={"status": "running"}).json()["count"] == 1
            assert started["worker"] in set(cluster.scheduler_info["workers"])
            assert wait_run(b, short)["status"] == "succeeded"
            first = wait_run(a, flood[0], until=("timed_out",), timeout_s=60)
            assert "wall-clock limit of 4 s" in first["error"]
            assert 0 < first["metrics"]["simulated_s"] < 600
            for run_id in flood[1:]:
                a.delete(f"/v1/runs/{run_id}")
                wait_run(a, run_id, until=("cancelled", "timed_out"), timeout_s=60)
            solve = a.post("/v1/runs", json=LONG_SOLVE).json()["id"]
            cut = wait_run(a, solve, until=FINAL, timeout_s=45)  # the whole solve: minutes
            assert cut["status"] == "timed_out", cut
            assert cut["metrics"] is not None  # stopped with what it computed, not killed


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


class DaskProcesses:
    """A real ``dask scheduler`` and ``dask worker`` as processes, each killable."""

    def __init__(self, tmp_path):
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.tmp_path = tmp_path
        self.scheduler: subprocess.Popen | None = None
        self.worker: subprocess.Popen | None = None

    def _spawn(self, *args: str) -> subprocess.Popen:
        log = open(self.tmp_path / f"dask-{args[0]}.log", "ab")
        return subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_" + args[0], *args[1:]],
            stdout=log,
            stderr=subprocess.STDOUT,
        )

    def start_scheduler(self) -> None:
        self.scheduler = self._spawn(
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--dashboard-address",
            ":0",
        )
        deadline = time.monotonic() + 60
        while not _listening(self.port):
            assert time.monotonic() < deadline and self.scheduler.poll() is None
            time.sleep(0.1)

    def start_worker(self) -> None:
        self.worker = self._spawn(
            "worker",
            f"tcp://{self.address}",
            "--nthreads",
            "1",
            "--nworkers",
            "1",
            "--dashboard-address",
            ":0",
        )

    def kill_scheduler(self) -> None:
        self.scheduler.kill()
        self.scheduler.wait(timeout=10)

    def stop(self) -> None:
        for process in (self.worker, self.scheduler):
            if process is not None and process.poll() is None:
                process.kill()
                process.wait(timeout=10)


def wait_health(client, state: str, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        health = client.get("/v1/health").json()
        if health["executor_state"] == state:
            return health
        assert time.monotonic() < deadline, health
        time.sleep(0.2)


@pytest.fixture
def dask_processes(tmp_path):
    processes = DaskProcesses(tmp_path)
    yield processes
    processes.stop()


@pytest.mark.slow
def test_zero_workers_is_reported_and_nothing_sits_running(dask_processes, tmp_path):
    dask_processes.start_scheduler()
    flags = ["--executor", f"dask://{dask_processes.address}"]
    with (
        ServerProcess(tmp_path / "data", flags) as server,
        httpx.Client(base_url=server.url, timeout=30) as client,
    ):
        assert wait_health(client, "no_workers")["workers"] == 0
        run_id = client.post("/v1/runs", json={"duration_s": 1.0}).json()["id"]
        time.sleep(2.0)  # several dispatch rounds: none may claim it
        assert client.get(f"/v1/runs/{run_id}").json()["status"] == "queued"
        dask_processes.start_worker()
        assert wait_run(client, run_id, timeout_s=90)["status"] == "succeeded"
        assert client.get("/v1/health").json()["executor_state"] == "ok"


@pytest.mark.slow
def test_run_completes_after_the_scheduler_is_killed_and_restarted(dask_processes, tmp_path):
    dask_processes.start_scheduler()
    dask_processes.start_worker()
    # About 1.5 s of wall time (the first progress comes after 0.2 s; the kill follows it).
    body = {
        "duration_s": 30.0,
        "plant": {"kind": "hydraulic", "step_s": 1e-5},
        "trajectory": {"segments": [{"duration_s": 30.0, "target_m": 0.0}]},
    }
    flags = ["--executor", f"dask://{dask_processes.address}"]
    with (
        ServerProcess(tmp_path / "data", flags) as server,
        httpx.Client(base_url=server.url, timeout=30) as client,
    ):
        wait_health(client, "ok")
        run_id = client.post("/v1/runs", json=body).json()["id"]
        wait_run(
            client, run_id, until=("running",), timeout_s=60, check=lambda r: r["progress"] > 0
        )
        dask_processes.kill_scheduler()
        wait_health(client, "disconnected", timeout_s=30)
        # Health turns "disconnected" first (nothing more is dispatched), then the run in
        # flight is given back: the two are not one transaction, so wait for the second.
        wait_run(client, run_id, until=("queued",), timeout_s=10)
        dask_processes.start_scheduler()
        # A Dask worker exits once its scheduler is gone (its nanny closes too), so the
        # deployment restarts both, as systemd or a cluster manager would.
        assert wait_health(client, "no_workers", timeout_s=60)["workers"] == 0
        dask_processes.start_worker()
        wait_health(client, "ok", timeout_s=90)
        done = wait_run(client, run_id, timeout_s=180)
        assert done["status"] == "succeeded" and done["attempt"] >= 2, done
        assert done["metrics"]["simulated_s"] == pytest.approx(30.0)
