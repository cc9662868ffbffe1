"""The bounds of one run and of one key on a real uvicorn server with two local workers:
the wall-clock limit (``timed_out``), the per-key cap on running runs, a large sweep
answered while health answers, a sweep cancelled whole, a worker killed while idle that
charges no run, and the per-key cap on event streams."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import httpx
import pytest

from tests.support.server_process import ServerProcess, wait_run

pytestmark = pytest.mark.slow  # real uvicorn servers with worker processes

KEYS = {"alice": "key-alice-bounds", "bob": "key-bob-bounds"}
FINAL = ("succeeded", "failed", "cancelled", "timed_out")
# About 36 s of CPU by the cost model, minutes of wall time on a loaded machine.
LONG_RUN = {
    "plant": {"kind": "hydraulic", "step_s": 1e-6},
    "duration_s": 60,
    "trajectory": {"segments": [{"duration_s": 60, "target_m": 0.0}]},
}
# One DE solve of tens of seconds: no step boundary where the worker could stop itself.
LONG_SOLVE = {
    "controller": {"kind": "mpc1", "solver": "de", "de_maxiter": 10000, "de_popsize": 100},
    "duration_s": 0.2,
}


def _serve(tmp_path_factory, name: str, env: dict[str, str]):
    folder = tmp_path_factory.mktemp(name)
    keys = folder / "keys.txt"
    keys.write_text("\n".join(KEYS.values()) + "\n")
    env = {"DDC_API_KEYS": str(keys), "DDC_CANCEL_GRACE_S": "0.5", **env}
    return ServerProcess(folder / "data", ["--workers", "2"], env=env)


def _client(server: ServerProcess, who: str) -> httpx.Client:
    headers = {"Authorization": f"Bearer {KEYS[who]}"}
    return httpx.Client(base_url=server.url, timeout=60, headers=headers)


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    env = {"DDC_MAX_RUN_SECONDS": "2", "DDC_MAX_RUN_WORK_S": "600"}
    with _serve(tmp_path_factory, "limited", env) as server:
        yield server


@pytest.mark.parametrize("body", [LONG_RUN, LONG_SOLVE], ids=["plant-loop", "one-long-solve"])
def test_a_run_past_the_wall_limit_is_stopped_and_ends_timed_out(limited, body):
    with _client(limited, "alice") as alice:
        run = alice.post("/v1/runs", json=body)
        assert run.status_code == 202 and run.json()["time_limit_s"] == 2, run.text
        stopped = wait_run(alice, run.json()["id"], until=FINAL, timeout_s=60)
        assert stopped["status"] == "timed_out", stopped
        assert "wall-clock limit of 2 s" in stopped["error"]
        after = wait_run(alice, alice.post("/v1/runs", json={"duration_s": 1}).json()["id"])
        assert after["status"] == "succeeded"  # the slot serves again


def test_a_run_priced_above_the_work_limit_is_refused_before_it_is_stored(limited):
    with _client(limited, "bob") as bob:
        de = {**LONG_SOLVE, "duration_s": 10}
        answer = bob.post("/v1/runs", json=de)
        assert answer.status_code == 422, answer.text
        detail = answer.json()["detail"][0]
        assert detail["loc"] == ["body", "controller", "de_maxiter"]
        assert detail["ctx"]["limit"] == 600 and detail["input"] > 600
        assert bob.get("/v1/runs").json()["count"] == 0


@pytest.fixture(scope="module")
def flooded(tmp_path_factory):
    with _serve(tmp_path_factory, "flooded", {}) as server:
        yield server


def test_another_keys_run_starts_within_5_s_while_one_key_floods(flooded):
    with _client(flooded, "alice") as alice, _client(flooded, "bob") as bob:
        flood = [alice.post("/v1/runs", json=LONG_RUN).json()["id"] for _ in range(4)]
        wait_run(alice, flood[0], until=("running",), check=lambda r: r["worker"])
        short = bob.post("/v1/runs", json={"duration_s": 1}).json()["id"]
        started = wait_run(
            bob, short, until=("running", "succeeded"), timeout_s=5, check=lambda r: r["worker"]
        )
        assert started["attempt"] == 1
        running = alice.get("/v1/runs", params={"status": "running"}).json()["count"]
        assert running == 1  # two workers: alice holds one at most
        for run_id in flood:
            alice.delete(f"/v1/runs/{run_id}")
        for run_id in flood:
            assert wait_run(alice, run_id, until=FINAL)["status"] == "cancelled"


def test_a_2000_point_sweep_on_a_50000_sample_base_is_answered_and_cancelled(flooded):
    samples = [[i * 0.01, 0.0] for i in range(50_000)]
    body = {
        "base": {"trajectory": {"samples": samples}, "duration_s": 0.1},
        "grid": {"controller.w4": [float(i) for i in range(2000)]},
    }
    with _client(flooded, "alice") as alice, httpx.Client(base_url=flooded.url) as probe:
        answered: list[int] = []
        done = threading.Event()

        def ask_health() -> None:
            while not done.wait(0.05):
                answered.append(probe.get("/v1/health", timeout=30).status_code)

        prober = threading.Thread(target=ask_health)
        prober.start()
        try:
            sweep = alice.post("/v1/sweeps", json=body)  # liveness: the client's 60 s
        finally:
            done.set()
            prober.join()
        assert sweep.status_code == 202, sweep.text[:500]
        assert answered and set(answered) == {200}
        sweep_id = sweep.json()["id"]
        assert sweep.json()["total"] == 2000
        cancelled = alice.delete(f"/v1/sweeps/{sweep_id}")
        assert cancelled.status_code == 200 and cancelled.json()["counts"]["queued"] == 0
        deadline = time.monotonic() + 60
        while (shown := alice.get(f"/v1/sweeps/{sweep_id}").json())["finished"] < 2000:
            assert time.monotonic() < deadline, shown["counts"]
            time.sleep(0.1)
        assert shown["counts"]["cancelled"] >= 1990  # a few ran before the cancel


@pytest.fixture(scope="module")
def lone(tmp_path_factory):
    """Two workers, no keys: one owner may use both; three event streams at most."""
    folder = tmp_path_factory.mktemp("lone")
    env = {"DDC_MAX_STREAMS_PER_KEY": "3"}
    with ServerProcess(folder / "data", ["--workers", "2"], env=env) as server:
        yield server


def _both_workers(client: httpx.Client) -> list[dict]:
    body = {
        "plant": {"kind": "hydraulic", "step_s": 1e-5},
        "duration_s": 10,
        "trajectory": {"segments": [{"duration_s": 10, "target_m": 0.0}]},
    }
    ids = [client.post("/v1/runs", json=body).json()["id"] for _ in range(2)]
    return [wait_run(client, run_id) for run_id in ids]


def _live_workers(client: httpx.Client, count: int) -> None:
    deadline = time.monotonic() + 30
    while (health := client.get("/v1/health").json())["workers"] != count:
        assert time.monotonic() < deadline, health
        time.sleep(0.05)


def test_a_worker_killed_while_idle_charges_no_run(lone):
    with httpx.Client(base_url=lone.url, timeout=60) as client:
        first = _both_workers(client)
        pids = {int(run["worker"].rsplit(":", 1)[1]) for run in first}
        assert len(pids) == 2 and all(run["status"] == "succeeded" for run in first)
        os.kill(min(pids), signal.SIGKILL)
        _live_workers(client, 1)  # health counts live workers
        second = _both_workers(client)
        assert [(r["status"], r["attempt"]) for r in second] == [("succeeded", 1)] * 2
        assert min(pids) not in {int(r["worker"].rsplit(":", 1)[1]) for r in second}
        _live_workers(client, 2)


def test_event_streams_are_capped_per_key_and_freed_when_closed(lone):
    with httpx.Client(base_url=lone.url, timeout=60) as client:
        run = client.post("/v1/runs", json=LONG_RUN).json()["id"]
        path = f"/v1/runs/{run}/events"
        with contextlib.ExitStack() as streams:
            for _ in range(3):
                opened = streams.enter_context(client.stream("GET", path))
                assert opened.status_code == 200
            refused = client.get(path)
            assert refused.status_code == 429 and "DDC_MAX_STREAMS_PER_KEY = 3" in refused.text
        deadline = time.monotonic() + 30
        while True:  # the server frees a stream once it sees the client gone
            with client.stream("GET", path) as again:
                if again.status_code == 200:
                    client.delete(f"/v1/runs/{run}")
                    events = [line for line in again.iter_lines() if line.startswith("event:")]
                    break
            assert time.monotonic() < deadline, "closed streams were never freed"
            time.sleep(0.2)
        assert events[-1] == "event: state"
