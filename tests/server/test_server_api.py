"""The job API end to end: a real uvicorn process, a real SQLite file, real workers."""

from __future__ import annotations

import concurrent.futures
import csv
import io
import json

import httpx
import pytest

from ddc_core import SimulationConfig
from tests.support.server_process import ServerProcess, wait_run

SHORT = {"duration_s": 2.0}
# Hydraulic plant at a 10 us step: about 50 ms of wall time per simulated second.
LONG = {
    "duration_s": 600.0,
    "plant": {"kind": "hydraulic", "step_s": 1e-5},
    "trajectory": {"segments": [{"duration_s": 600.0, "target_m": 0.0}]},
}
STROKE = {
    "system": {"stiffness_n_per_m": 1e4},
    "trajectory": {
        "segments": [{"duration_s": 1, "target_m": 0.25}, {"duration_s": 2, "target_m": 0.25}]
    },
}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("api") / "data", ["--workers", "2"]) as srv:
        yield srv


@pytest.fixture
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as c:
        yield c


def submit(client, body, **headers) -> dict:
    response = client.post("/v1/runs", json=body, headers=headers)
    assert response.status_code == 202, response.text
    return response.json()


def test_submit_poll_and_metrics(client):
    run = submit(client, SHORT)
    assert run["status"] == "queued" and run["progress"] == 0.0
    assert run["links"]["self"] == f"/v1/runs/{run['id']}"
    done = wait_run(client, run["id"])
    assert done["status"] == "succeeded", done
    assert done["progress"] == 1.0 and done["error"] is None
    assert done["metrics"]["simulated_s"] == pytest.approx(2.0)
    assert done["metrics"]["e_rms_mm"] >= 0 and done["metrics"]["n_shift"] > 0
    assert done["created_at"] <= done["started_at"] <= done["finished_at"]
    assert done["config"] == SimulationConfig.model_validate(SHORT).model_dump(mode="json")


def test_timeseries_json_and_csv_agree(client):
    run = wait_run(client, submit(client, SHORT)["id"])
    as_json = client.get(f"/v1/runs/{run['id']}/timeseries").json()
    columns = as_json["columns"]
    assert columns[:3] == ["t_s", "x_ref_m", "x_m"] and "power_w" in columns
    assert len(as_json["data"]["t_s"]) == 201  # t = 0 and 2 s at 100 Hz
    response = client.get(f"/v1/runs/{run['id']}/timeseries", params={"format": "csv"})
    assert response.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(response.text)))
    assert rows[0] == columns and len(rows) == 202
    x_col = columns.index("x_m")
    assert [float(r[x_col]) for r in rows[1:]] == pytest.approx(
        as_json["data"]["x_m"], rel=1e-6, abs=1e-9
    )


def test_events_stream_progress_then_final_state(client):
    body = {**LONG, "duration_s": 30.0}
    run = submit(client, body)
    progress, final = [], None
    with client.stream("GET", f"/v1/runs/{run['id']}/events", timeout=60) as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        event = None
        for line in stream.iter_lines():
            if line.startswith("event: "):
                event = line.removeprefix("event: ")
            elif line.startswith("data: "):
                data = json.loads(line.removeprefix("data: "))
                if event == "progress":
                    progress.append(data["progress"])
                else:
                    final = data
    assert final is not None and final["status"] == "succeeded"
    assert final["metrics"]["simulated_s"] == pytest.approx(30.0)
    assert progress == sorted(progress)
    assert any(0.0 < p < 1.0 for p in progress), progress


def test_cancel_queued_and_running(client):
    long_runs = [submit(client, LONG) for _ in range(2)]
    for run in long_runs:
        wait_run(client, run["id"], until=("running",), check=lambda r: r["progress"] > 0)
    queued = submit(client, SHORT)
    response = client.delete(f"/v1/runs/{queued['id']}")
    assert response.status_code == 200
    assert response.json()["status"] == "cancelled"
    for run in long_runs:
        flagged = client.delete(f"/v1/runs/{run['id']}").json()
        assert flagged["cancel_requested"] is True
    for run in long_runs:
        stopped = wait_run(client, run["id"], timeout_s=10)
        assert stopped["status"] == "cancelled", stopped
        assert 0 < stopped["metrics"]["simulated_s"] < 600
        assert stopped["message"].startswith("cancelled after")
    never = client.get(f"/v1/runs/{queued['id']}").json()
    assert never["status"] == "cancelled" and never["attempt"] == 0
    assert never["started_at"] is None and never["metrics"] is None
    assert client.get(f"/v1/runs/{queued['id']}/timeseries").status_code == 409
    assert client.delete(f"/v1/runs/{queued['id']}").status_code == 204  # finished: deleted
    assert client.get(f"/v1/runs/{queued['id']}").status_code == 404


def test_stroke_exceeded_is_failed_with_the_message(client):
    run = wait_run(client, submit(client, STROKE)["id"])
    assert run["status"] == "failed" and run["stroke_exceeded"] is True
    assert run["error"].startswith("left the stroke") and run["metrics"] is not None
    assert client.get(f"/v1/runs/{run['id']}/timeseries").status_code == 200


def test_pagination_visits_every_run_once(client):
    mine = {submit(client, SHORT)["id"] for _ in range(5)}
    seen, cursor, pages = [], None, 0
    while True:
        params = {"limit": 2, **({"cursor": cursor} if cursor else {})}
        page = client.get("/v1/runs", params=params).json()
        pages += 1
        seen += [r["id"] for r in page["data"]]
        assert len(page["data"]) <= 2
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert len(seen) == len(set(seen)) == page["count"]
    assert mine <= set(seen) and pages == -(-page["count"] // 2)
    for run_id in mine:
        wait_run(client, run_id)
    done = client.get("/v1/runs", params={"status": "succeeded", "limit": 500}).json()
    assert mine <= {r["id"] for r in done["data"]}
    assert all(r["status"] == "succeeded" for r in done["data"])
    assert done["count"] == len(done["data"])


def test_idempotency_key_returns_the_same_run(client, server):
    first = submit(client, SHORT, **{"Idempotency-Key": "lab-7"})
    again = submit(client, SHORT, **{"Idempotency-Key": "lab-7"})
    assert again["id"] == first["id"]
    other = client.post("/v1/runs", json={"duration_s": 3.0}, headers={"Idempotency-Key": "lab-7"})
    assert other.status_code == 409

    def post(_):
        with httpx.Client(base_url=server.url, timeout=30) as c:
            return c.post("/v1/runs", json=SHORT, headers={"Idempotency-Key": "race"}).json()["id"]

    with concurrent.futures.ThreadPoolExecutor(8) as pool:
        assert len(set(pool.map(post, range(16)))) == 1


def test_unknown_ids_are_404(client):
    assert client.get("/v1/runs/run_nope").status_code == 404
    assert client.delete("/v1/runs/run_nope").status_code == 404
    assert client.get("/v1/runs/run_nope/events").status_code == 404
    assert client.get("/v1/runs/run_nope/timeseries").status_code == 404
    assert client.get("/v1/sweeps/swp_nope").status_code == 404


@pytest.mark.parametrize(
    "body, field, words",
    [
        ({"duration_s": 700}, "duration_s", "less than or equal to 600"),
        ({"controller": {"kind": "pid", "w4": -1}}, "w4", "greater than or equal to 0"),
        ({"controller": {"kind": "lqr"}}, "controller", "pid"),
        ({"output_rate_hz": 5000}, "output_rate_hz", "less than or equal to 1000"),
    ],
)
def test_validation_errors_name_field_value_and_range(client, body, field, words):
    response = client.post("/v1/runs", json=body)
    assert response.status_code == 422
    problem = response.json()["detail"][0]
    assert field in problem["loc"] and words in problem["msg"]


def test_sweep_table_and_pareto_front(client):
    body = {"base": SHORT, "grid": {"controller.w4": [0.0, 30.0, 300.0, 3000.0]}}
    response = client.post("/v1/sweeps", json=body)
    assert response.status_code == 202, response.text
    sweep = response.json()
    assert sweep["total"] == 4 and sweep["counts"]["queued"] + sweep["counts"]["running"] <= 4
    for point in sweep["points"]:
        wait_run(client, point["run_id"])
    sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
    assert sweep["finished"] == 4 and sweep["progress"] == 1.0
    assert [p["overrides"]["controller.w4"] for p in sweep["points"]] == [0, 30, 300, 3000]
    points = sweep["points"]
    assert all(p["status"] == "succeeded" and p["e_used_kj"] is not None for p in points)
    front = sweep["pareto_front"]
    assert front and set(front) <= {p["index"] for p in points}
    for p in points:  # a point is on the front exactly when nothing dominates it
        dominated = any(
            q["e_used_kj"] <= p["e_used_kj"]
            and q["e_mse_mm2"] <= p["e_mse_mm2"]
            and (q["e_used_kj"], q["e_mse_mm2"]) != (p["e_used_kj"], p["e_mse_mm2"])
            for q in points
        )
        assert (p["index"] in front) == (not dominated)
    listed = client.get("/v1/runs", params={"sweep_id": sweep["id"]}).json()
    assert listed["count"] == 4


def test_sweep_points_and_grid_errors(client):
    response = client.post(
        "/v1/sweeps",
        json={"base": SHORT, "points": [{"controller.w4": 1.0}, {"plant.kind": "hydraulic"}]},
    )
    assert response.status_code == 202, response.text
    assert [p["overrides"] for p in response.json()["points"]] == [
        {"controller.w4": 1.0},
        {"plant.kind": "hydraulic"},
    ]
    too_big = client.post(
        "/v1/sweeps",
        json={"grid": {"controller.w4": list(range(50)), "controller.kc": list(range(1, 42))}},
    )
    assert too_big.status_code == 422
    problem = too_big.json()["detail"][0]
    assert problem["loc"] == ["body", "grid"] and problem["ctx"]["limit"] == 2000
    assert problem["input"] == 2050
    bad_path = client.post("/v1/sweeps", json={"grid": {"controller.nope": [1]}})
    assert bad_path.status_code == 422 and "controller.nope" in bad_path.json()["detail"][0]["msg"]
    bad_value = client.post("/v1/sweeps", json={"grid": {"controller.w4": [-5]}})
    assert bad_value.status_code == 422 and "w4" in json.dumps(bad_value.json())


def test_system_health_and_openapi(client):
    system = client.get("/v1/system").json()
    forces = [level["force_n"] for level in system["levels"]]
    assert len(forces) == 27 and forces == sorted(forces)
    assert forces[0] == pytest.approx(-329.2e3, abs=100) and forces[-1] == pytest.approx(
        381.2e3, abs=100
    )
    assert system["defaults"] == SimulationConfig().model_dump(mode="json")
    assert "pid" in system["controller_kinds"] and system["limits"]["max_sweep_points"] == 2000
    health = client.get("/v1/health").json()
    assert health["status"] == "ok" and health["executor"] == "local"
    paths = client.get("/openapi.json").json()["paths"]
    assert {
        "/v1/runs",
        "/v1/runs/{run_id}",
        "/v1/runs/{run_id}/events",
        "/v1/sweeps",
        "/v1/sweeps/{sweep_id}",
        "/v1/system",
        "/v1/health",
    } <= set(paths)


def test_body_above_the_limit_is_413(client):
    samples = [[i * 0.01, 0.0] for i in range(300_000)]
    response = client.post("/v1/runs", json={"trajectory": {"samples": samples}})
    assert response.status_code == 413
    assert "limit" in response.json()["detail"]
    assert client.get("/v1/health").status_code == 200


def test_405_lists_every_method_of_the_path(client):
    response = client.request("OPTIONS", "/v1/runs")
    assert response.status_code == 405 and response.headers["allow"] == "GET, POST"
    response = client.put("/v1/runs/run_x", json={})
    assert response.status_code == 405 and response.headers["allow"] == "DELETE, GET"
