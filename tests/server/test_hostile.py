"""Hostile and careless requests against a real uvicorn process: one test per finding.

Each is refused with a 4xx naming the field, or the service recovers as stated, while a
prober thread asks ``/v1/health`` every 50 ms throughout and checks that every probe was
answered. No test asserts how fast: on a shared, loaded machine that measures the other
load; ``benchmarks/load.py`` measures the latencies, side by side.
"""

from __future__ import annotations

import os
import signal
import stat
import threading
import time

import httpx
import pytest

from tests.support.dashboard_probe import wait_until
from tests.support.loopback import loopback
from tests.support.server_process import ServerProcess, wait_run

pytestmark = pytest.mark.slow  # real uvicorn servers with worker processes, probed throughout

KEYS = {"alice": "key-alice-0123", "bob": "key-bob-4567"}


class HealthProber:
    """Asks ``/v1/health`` every 50 ms on its own connection; :meth:`check` asserts that
    every probe was answered."""

    def __init__(self, url: str):
        self.url = url
        self.latencies: list[float] = []
        self.failures: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        with httpx.Client(base_url=self.url, timeout=5) as client:
            while not self._stop.wait(0.05):
                t0 = time.perf_counter()
                try:
                    ok = client.get("/v1/health").json() == {"status": "ok"}
                except httpx.HTTPError as exc:
                    ok, exc_text = False, repr(exc)
                else:
                    exc_text = "unexpected body"
                self.latencies.append(time.perf_counter() - t0)
                if not ok:
                    self.failures.append(exc_text)

    def reset(self) -> None:
        """Forget the probes so far."""
        self.latencies, self.failures = [], []

    def check(self) -> None:
        """Assert that every probe since the last check was answered (waiting for two
        more, so that the server answers after the test too), then start afresh."""
        count = len(self.latencies)
        deadline = time.monotonic() + 5
        while len(self.latencies) < count + 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        seen, failures = len(self.latencies) - count, self.failures
        self.reset()
        assert not failures, failures
        assert seen >= 2, "the prober got no answers after the test"

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    keys = folder / "keys.txt"
    keys.write_text("\n".join(KEYS.values()) + "\n")
    env = {
        "DDC_API_KEYS": str(keys),
        "DDC_CANCEL_GRACE_S": "0.7",
        "DDC_WORKER_MEMORY_BYTES": str(6 << 30),
    }
    with ServerProcess(folder / "data", ["--workers", "2"], env=env) as srv:
        yield srv


@pytest.fixture(scope="module")
def prober(server):
    probe = HealthProber(server.url)
    wait_until(lambda: probe.latencies, 30, "the prober's first answer")
    probe.reset()
    yield probe
    probe.stop()


@pytest.fixture
def alice(server, prober):
    with httpx.Client(
        base_url=server.url, timeout=60, headers={"Authorization": f"Bearer {KEYS['alice']}"}
    ) as client:
        yield client
    prober.check()


@pytest.fixture
def bob(server):
    with httpx.Client(
        base_url=server.url, timeout=60, headers={"Authorization": f"Bearer {KEYS['bob']}"}
    ) as client:
        yield client


def refused(response: httpx.Response, loc: list, words: str = "") -> dict:
    assert response.status_code == 422, response.text
    problem = response.json()["detail"][0]
    assert problem["loc"] == ["body", *loc], problem
    assert words in problem["msg"], problem
    return problem


def worker_pid(run: dict) -> int:
    return int(run["worker"].rsplit(":", 1)[1])


def test_unbounded_cost_is_refused_naming_the_field_and_the_estimate(alice):
    pid_at_1us = {
        "plant": {"step_s": 1e-6},
        "controller": {"kind": "pid", "sample_time_s": 1e-6},
        "duration_s": 600,
    }
    problem = refused(alice.post("/v1/runs", json=pid_at_1us), ["plant", "step_s"], "plant steps")
    assert problem["input"] == pytest.approx(6e8) and problem["ctx"]["limit"] == 1e8
    refused(
        alice.post("/v1/runs", json={"plant": {"step_s": 1e-9}, "duration_s": 1}),
        ["plant", "step_s"],
        "1e+09 plant steps",
    )
    de = {
        "controller": {"kind": "mpc1", "solver": "de", "de_maxiter": 10000, "de_popsize": 1000},
        "duration_s": 0.1,
    }
    refused(alice.post("/v1/runs", json=de), ["controller", "de_maxiter"], "s of CPU")
    refused(alice.post("/v1/runs", json={"plant": {"step_s": 1e-300}}), ["plant", "step_s"])
    tiny = {"trajectory": {"samples": [[0, 0], [5e-324, 0]]}}
    refused(alice.post("/v1/runs", json=tiny), ["duration_s"], "less than one plant step")
    sweep = alice.post(
        "/v1/sweeps", json={"base": {"duration_s": 1}, "points": [{"plant.step_s": 1e-9}]}
    )
    refused(sweep, ["points", "plant", "step_s"])
    assert alice.get("/v1/runs").json()["count"] == 0  # nothing was stored


def test_trajectory_size_is_capped(alice):
    limit = alice.get("/v1/system").json()["limits"]["max_trajectory_samples"]
    assert isinstance(limit, int)
    samples = [[i * 1e-3, 0.0] for i in range(limit + 1)]
    problem = refused(
        alice.post("/v1/runs", json={"trajectory": {"samples": samples}}),
        ["trajectory", "samples"],
        "limit",
    )
    assert problem["input"] == limit + 1


def test_each_worker_runs_under_a_memory_limit(alice):
    run = wait_run(alice, alice.post("/v1/runs", json={"duration_s": 1}).json()["id"])
    limits = open(f"/proc/{worker_pid(run)}/limits").read()
    line = next(x for x in limits.splitlines() if x.startswith("Max address space"))
    assert line.split()[3] == str(6 << 30), line


@pytest.mark.parametrize(
    "body",
    [
        # the plant loop: hydraulic at 1 us, 0.5 s of wall time per simulated second
        {
            "plant": {"kind": "hydraulic", "step_s": 1e-6},
            "duration_s": 60,
            "trajectory": {"segments": [{"duration_s": 60, "target_m": 0.0}]},
        },
        # differential evolution: seconds inside each solve, no step boundary in between
        {
            "controller": {"kind": "mpc1", "solver": "de", "de_maxiter": 10000, "de_popsize": 100},
            "duration_s": 0.2,
        },
    ],
    ids=["plant-loop", "de-solver"],
)
def test_cancel_stops_a_running_run(alice, body):
    run = alice.post("/v1/runs", json=body).json()
    assert run["status"] == "queued", run
    wait_run(alice, run["id"], until=("running",), check=lambda r: r["worker"])
    time.sleep(0.5)  # well inside its work
    assert alice.delete(f"/v1/runs/{run['id']}").json()["cancel_requested"] is True
    stopped = wait_run(alice, run["id"], timeout_s=30)  # liveness: the grace is 0.7 s
    assert stopped["status"] == "cancelled", stopped
    after = wait_run(alice, alice.post("/v1/runs", json={"duration_s": 1}).json()["id"])
    assert after["status"] == "succeeded"  # the slot serves again (a fresh worker if killed)


def test_a_dead_worker_costs_only_its_own_run_an_attempt(alice, bob):
    body = {
        "plant": {"kind": "hydraulic", "step_s": 1e-5},
        "duration_s": 40,
        "trajectory": {"segments": [{"duration_s": 40, "target_m": 0.0}]},
    }
    # Two keys: one key runs on every worker but one.
    victim = alice.post("/v1/runs", json=body).json()["id"]
    bystander = bob.post("/v1/runs", json=body).json()["id"]
    running = [
        wait_run(client, r, until=("running",), check=lambda r: r["worker"])
        for client, r in ((alice, victim), (bob, bystander))
    ]
    os.kill(worker_pid(running[0]), signal.SIGKILL)
    retried = wait_run(
        alice, victim, until=("running",), check=lambda r: r["attempt"] == 2 and r["worker"]
    )
    os.kill(worker_pid(retried), signal.SIGKILL)  # a second death: the victim fails
    failed = wait_run(alice, victim, timeout_s=30)
    assert failed["status"] == "failed" and "died on each of 2 attempts" in failed["error"]
    untouched = bob.get(f"/v1/runs/{bystander}").json()
    assert untouched["status"] == "running" and untouched["attempt"] == 1
    assert untouched["worker"] == running[1]["worker"]
    bob.delete(f"/v1/runs/{bystander}")
    assert wait_run(bob, bystander)["status"] == "cancelled"
    metrics = alice.get("/metrics").text
    assert "ddc_worker_deaths_total 2.0" in metrics


def test_dispatch_is_fair_between_keys(alice, bob):
    slow = {
        "plant": {"kind": "hydraulic", "step_s": 1e-5},
        "duration_s": 20.0,
        "trajectory": {"segments": [{"duration_s": 20.0, "target_m": 0.0}]},
    }
    flood = alice.post(
        "/v1/sweeps", json={"base": slow, "grid": {"controller.w4": list(range(12))}}
    )
    assert flood.status_code == 202, flood.text
    sweep_id = flood.json()["id"]
    wait_run(alice, flood.json()["points"][0]["run_id"], until=("running",))
    short = bob.post("/v1/runs", json={"duration_s": 1.0}).json()
    done = wait_run(bob, short["id"], timeout_s=60)
    assert done["status"] == "succeeded"
    points = alice.get("/v1/runs", params={"sweep_id": sweep_id, "limit": 100}).json()["data"]
    started_before = [p for p in points if p["started_at"] and p["started_at"] < done["started_at"]]
    assert len(started_before) <= 3, [p["sweep_index"] for p in started_before]
    for point in points:
        alice.delete(f"/v1/runs/{point['id']}")


def test_big_bodies_are_stored_once_listed_as_summaries_and_streamed(alice, server):
    samples = [[i * 0.01, 0.0] for i in range(20_000)]  # a 200 s reference
    base = {"trajectory": {"samples": samples}, "duration_s": 2.0}
    sweep = alice.post(
        "/v1/sweeps", json={"base": base, "grid": {"controller.w4": list(range(30))}}
    )
    assert sweep.status_code == 202, sweep.text
    listed = alice.get("/v1/runs", params={"limit": 50})
    assert len(listed.content) < 100_000 and "config" not in listed.json()["data"][0]
    first = sweep.json()["points"][3]["run_id"]
    shown = alice.get(f"/v1/runs/{first}").json()
    assert shown["config"]["controller"]["w4"] == 3
    assert len(shown["config"]["trajectory"]["samples"]) == 20_000
    db = server.data_dir / "ddc.sqlite3"
    wal = server.data_dir / "ddc.sqlite3-wal"
    stored = db.stat().st_size + (wal.stat().st_size if wal.exists() else 0)
    assert stored < 3_000_000  # the base is ~0.4 MB of JSON: once, not 30 times
    for point in sweep.json()["points"]:
        alice.delete(f"/v1/runs/{point['run_id']}")
    long = wait_run(
        alice,
        alice.post("/v1/runs", json={"duration_s": 120, "output_rate_hz": 1000}).json()["id"],
        timeout_s=120,
    )
    path = f"/v1/runs/{long['id']}/timeseries"
    with alice.stream("GET", path, params={"format": "csv"}) as response:
        chunks = [len(c) for c in response.iter_bytes()]
    assert sum(chunks) > 5_000_000 and len(chunks) > 3  # sent in pieces
    every = alice.get(path, params={"every": 100}).json()
    assert len(every["data"]["t_s"]) == 1201
    assert every["data"]["t_s"][1] == pytest.approx(0.1)
    csv_rows = alice.get(path, params={"format": "csv", "every": 100}).text.splitlines()
    assert len(csv_rows) == 1202 and csv_rows[0].split(",") == every["columns"]


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_422_and_the_connection_lives(alice, literal):
    for path, body, loc in (
        ("/v1/runs", f'{{"duration_s": {literal}}}', ["duration_s"]),
        ("/v1/runs", f'{{"controller": {{"kind": "pid", "w4": {literal}}}}}', ["controller", "w4"]),
        (
            "/v1/sweeps",
            f'{{"grid": {{"controller.w4": [1, {literal}]}}}}',
            ["grid", "controller.w4", 1],
        ),
    ):
        response = alice.post(path, content=body, headers={"content-type": "application/json"})
        problem = refused(response, loc, "not a finite number")
        assert problem["input"] == literal
    assert alice.get("/v1/health").status_code == 200  # same keep-alive connection


def test_empty_segments_unknown_sweep_fields_and_empty_idempotency_key(alice):
    for body in (
        {"trajectory": {"segments": []}},
        {"trajectory": {"segments": []}, "duration_s": 1},
    ):
        refused(alice.post("/v1/runs", json=body), ["trajectory", "segments"], "at least one")
    typo = alice.post(
        "/v1/sweeps", json={"bsae": {"duration_s": 1}, "points": [{"controller.w4": 1}]}
    )
    assert typo.status_code == 422 and typo.json()["detail"][0]["loc"] == ["body", "bsae"]
    empty_key = alice.post("/v1/runs", json={"duration_s": 1}, headers={"Idempotency-Key": ""})
    assert empty_key.status_code == 422
    assert empty_key.json()["detail"][0]["loc"] == ["header", "idempotency-key"]


def test_health_without_a_key_is_liveness_only(alice, server):
    assert loopback.get(server.url + "/v1/health").json() == {"status": "ok"}
    detail = alice.get("/v1/health").json()
    assert detail["executor"] == "local" and detail["executor_state"] == "ok"
    assert detail["workers"] == 2 and {"queued", "running", "version"} <= set(detail)
    assert loopback.get(server.url + "/metrics").status_code == 401
    metrics = alice.get("/metrics")
    assert metrics.headers["content-type"].startswith("text/plain")
    for name in (
        'ddc_runs{status="succeeded"}',
        "ddc_queue_depth",
        "ddc_executor_state",
        "ddc_run_duration_seconds_bucket",
        "ddc_queue_wait_seconds_count",
    ):
        assert name in metrics.text, name


def test_data_files_are_private(server):
    assert stat.S_IMODE(server.data_dir.stat().st_mode) == 0o700
    for path in server.data_dir.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
