"""API keys, per-key isolation and the server's limits (401, 404, 413, 422, 429)."""

from __future__ import annotations

import httpx
import pytest

from tests.support.server_process import ServerProcess, wait_run

pytestmark = pytest.mark.slow  # a real server

# Within the 10 s duration limit below, but at a 2 us step (about 0.2 s of wall time per
# simulated second) it outlasts the test's cancel by far.
LONG = {
    "duration_s": 10.0,
    "plant": {"kind": "hydraulic", "step_s": 2e-6},
    "trajectory": {"segments": [{"duration_s": 10.0, "target_m": 0.0}]},
}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("access")
    keys = folder / "keys.txt"
    keys.write_text("# lab keys\nkey-alice\n\nkey-bob\n")
    env = {
        "DDC_API_KEYS": str(keys),
        "DDC_MAX_QUEUED_PER_KEY": "2",
        "DDC_MAX_DURATION_S": "10",
        "DDC_MAX_SWEEP_POINTS": "5",
        "DDC_MAX_BODY_BYTES": "4096",
    }
    with ServerProcess(folder / "data", ["--workers", "1"], env=env) as srv:
        yield srv


def client_for(server, key: str | None) -> httpx.Client:
    headers = {"Authorization": f"Bearer {key}"} if key else {}
    return httpx.Client(base_url=server.url, headers=headers, timeout=30)


def test_keys_are_required_except_for_health(server):
    with client_for(server, None) as anonymous, client_for(server, "key-mallory") as wrong:
        assert anonymous.get("/v1/health").status_code == 200
        for c in (anonymous, wrong):
            for method, path in (
                ("GET", "/v1/runs"),
                ("POST", "/v1/runs"),
                ("GET", "/v1/system"),
                ("POST", "/v1/sweeps"),
            ):
                response = c.request(method, path, json={})
                assert response.status_code == 401, (method, path, response.text)
                assert response.headers["www-authenticate"] == "Bearer"


def test_each_key_sees_only_its_own_work(server):
    with client_for(server, "key-alice") as alice, client_for(server, "key-bob") as bob:
        run = alice.post("/v1/runs", json={"duration_s": 1.0}).json()
        sweep = alice.post(
            "/v1/sweeps", json={"base": {"duration_s": 1.0}, "points": [{"controller.w4": 1.0}]}
        ).json()
        assert wait_run(alice, run["id"])["status"] == "succeeded"
        for path in (
            f"/v1/runs/{run['id']}",
            f"/v1/runs/{run['id']}/timeseries",
            f"/v1/runs/{run['id']}/events",
            f"/v1/sweeps/{sweep['id']}",
        ):
            assert bob.get(path).status_code == 404, path
            assert alice.get(path).status_code == 200, path
        assert bob.delete(f"/v1/runs/{run['id']}").status_code == 404
        assert run["id"] not in {r["id"] for r in bob.get("/v1/runs").json()["data"]}
        assert run["id"] in {r["id"] for r in alice.get("/v1/runs").json()["data"]}
        # The same Idempotency-Key under two keys makes two runs.
        a = alice.post("/v1/runs", json={"duration_s": 1.0}, headers={"Idempotency-Key": "k"})
        b = bob.post("/v1/runs", json={"duration_s": 1.0}, headers={"Idempotency-Key": "k"})
        assert a.json()["id"] != b.json()["id"]
        wait_run(alice, a.json()["id"])
        wait_run(bob, b.json()["id"])


def test_queued_work_limit_is_429_with_retry_after(server):
    with client_for(server, "key-alice") as alice, client_for(server, "key-bob") as bob:
        held = [alice.post("/v1/runs", json=LONG).json() for _ in range(2)]
        refused = alice.post("/v1/runs", json={"duration_s": 1.0})
        assert refused.status_code == 429
        assert int(refused.headers["retry-after"]) > 0 and "limit of 2" in refused.text
        sweep = alice.post(
            "/v1/sweeps", json={"base": {"duration_s": 1.0}, "points": [{"controller.w4": 1.0}]}
        )
        assert sweep.status_code == 429
        other = bob.post("/v1/runs", json={"duration_s": 1.0})
        assert other.status_code == 202  # bob's queue is his own
        for run in held:
            alice.delete(f"/v1/runs/{run['id']}")
        for run in held:
            assert wait_run(alice, run["id"])["status"] == "cancelled"
        assert alice.post("/v1/runs", json={"duration_s": 1.0}).status_code == 202


def test_duration_sweep_size_and_body_limits(server):
    with client_for(server, "key-bob") as bob:
        for body in ({"duration_s": 20.0}, {}):  # {} runs the 38 s default trajectory
            response = bob.post("/v1/runs", json=body)
            assert response.status_code == 422
            problem = response.json()["detail"][0]
            assert problem["loc"] == ["body", "duration_s"] and problem["ctx"]["limit"] == 10
            assert problem["input"] == (20.0 if body else 38.0)
        sweep = bob.post(
            "/v1/sweeps",
            json={"base": {"duration_s": 1.0}, "grid": {"controller.w4": [0, 1, 2, 3, 4, 5]}},
        )
        assert sweep.status_code == 422
        problem = sweep.json()["detail"][0]
        assert problem["loc"] == ["body", "grid"] and problem["ctx"]["limit"] == 5
        long_point = bob.post(
            "/v1/sweeps", json={"base": {"duration_s": 1.0}, "points": [{"duration_s": 30.0}]}
        )
        assert long_point.status_code == 422
        assert long_point.json()["detail"][0]["loc"] == ["body", "points", "duration_s"]
        big = bob.post(
            "/v1/runs", json={"trajectory": {"samples": [[i, 0.0] for i in range(1000)]}}
        )
        assert big.status_code == 413
        chunked = bob.post(
            "/v1/runs",
            content=iter([b'{"duration_s": 1.0', b" " * 5000, b"}"]),
            headers={"content-type": "application/json"},
        )
        assert chunked.status_code == 413
