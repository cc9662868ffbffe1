"""The Dask executor: a real LocalCluster (2 worker processes, 1 thread each)."""

from __future__ import annotations

import httpx
import pytest

from tests.support.server_process import ServerProcess, wait_run

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.dask

LONG = {"duration_s": 600.0, "plant": {"kind": "hydraulic", "step_s": 1e-5},
        "trajectory": {"segments": [{"duration_s": 600.0, "target_m": 0.0}]}}


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as local:
        yield local


def test_sweep_progress_and_cancel_through_dask(cluster, tmp_path):
    address = cluster.scheduler_address.removeprefix("tcp://")
    workers = set(cluster.scheduler_info["workers"])
    with ServerProcess(tmp_path / "data", ["--executor", f"dask://{address}"]) as server, \
            httpx.Client(base_url=server.url, timeout=30) as client:
        assert client.get("/v1/health").json()["executor"] == f"dask://{address}"
        sweep = client.post("/v1/sweeps", json={
            "base": {"duration_s": 2.0},
            "grid": {"controller.w4": [0.0, 100.0], "plant.kind": ["ideal", "hydraulic"]}})
        assert sweep.status_code == 202, sweep.text
        for point in sweep.json()["points"]:
            run = wait_run(client, point["run_id"], timeout_s=90)
            assert run["status"] == "succeeded", run
            assert run["worker"] in workers
        table = client.get(f"/v1/sweeps/{sweep.json()['id']}").json()
        assert table["finished"] == 4 and table["pareto_front"]

        long_run = client.post("/v1/runs", json=LONG).json()["id"]
        moving = wait_run(client, long_run, until=("running",),
                          check=lambda r: 0 < r["progress"] < 1)
        assert moving["worker"] in workers  # progress came back from the Dask worker
        client.delete(f"/v1/runs/{long_run}")
        stopped = wait_run(client, long_run, timeout_s=15)
        assert stopped["status"] == "cancelled"
        assert stopped["metrics"]["simulated_s"] < 600
