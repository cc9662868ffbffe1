"""The runs panel against a tiny real job API (FastAPI + uvicorn on a free port)."""

import socket
import threading
import time
import uuid

import pytest
import uvicorn
from fastapi import FastAPI

from ddc_core.config import SimulationConfig
from tests.support.dashboard_probe import ProbeClient
from web.app import Dashboard
from web.runs import RunsClient, RunsPoller, format_runs_markdown


def make_fake_api():
    """The two routes of the job API contract, keeping runs in a list."""
    app = FastAPI()
    app.state.runs = []
    app.state.peers = []  # each request's (host, port): one port per TCP connection

    @app.middleware("http")
    async def note_peer(request, call_next):
        app.state.peers.append((request.client.host, request.client.port))
        return await call_next(request)

    @app.post("/v1/runs", status_code=202)
    def create(config: SimulationConfig):
        run = {
            "id": f"run_{uuid.uuid4().hex}",
            "status": "succeeded",
            "progress": 1.0,
            "config": config.model_dump(mode="json"),
            "metrics": {"e_rms_mm": 1.25, "e_max_mm": 3.5, "p_used_kw": 7.75, "n_shift": 42},
        }
        app.state.runs.insert(0, run)
        return {"id": run["id"], "status": "queued"}

    @app.get("/v1/runs")
    def recent(limit: int = 10):
        return {"data": app.state.runs[:limit], "count": len(app.state.runs)}

    return app


@pytest.fixture
def fake_api():
    app = make_fake_api()
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    end = time.monotonic() + 10
    while not server.started and time.monotonic() < end:
        time.sleep(0.02)
    yield app, f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(timeout=10)
    sock.close()


def test_client_submits_a_config_and_lists_runs(fake_api):
    app, url = fake_api
    client = RunsClient(url)
    config = SimulationConfig(controller={"kind": "pid", "w4": 12.0})
    answer = client.submit(config)
    assert answer["status"] == "queued" and answer["id"].startswith("run_")
    runs = client.recent(limit=10)
    assert [r["id"] for r in runs] == [answer["id"]]
    assert SimulationConfig.model_validate(app.state.runs[0]["config"]) == config


def test_the_poller_and_a_submit_share_one_connection_to_the_api(fake_api):
    app, url = fake_api
    client = RunsClient(url)
    poller = RunsPoller(client, period_s=0.05)
    poller.subscribe(None)  # a keyless session lists every round
    try:
        end = time.monotonic() + 30
        while poller.requests < 5 and time.monotonic() < end:
            time.sleep(0.05)
        client.submit(SimulationConfig())
    finally:
        poller.stop()
        client.close()
    assert len(app.state.peers) >= 6
    assert len(set(app.state.peers)) == 1, app.state.peers


def test_poller_reports_an_unreachable_api():
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens there now
    poller = RunsPoller(RunsClient(f"http://127.0.0.1:{port}", timeout_s=0.5), period_s=0.2)
    try:
        end = time.monotonic() + 5
        while not poller.view(None).error and time.monotonic() < end:
            time.sleep(0.05)
        view = poller.view(None)
        assert "not reachable" in view.error and view.runs == ()
        assert poller.keys_required is None
    finally:
        poller.stop()


def test_markdown_table_shows_status_progress_and_metrics():
    text = format_runs_markdown(
        [
            {
                "id": "run_abcdef123456",
                "status": "succeeded",
                "progress": 1.0,
                "metrics": {"e_rms_mm": 1.234, "e_max_mm": 2.5, "p_used_kw": 6.0, "n_shift": 9},
            },
            {"id": "run_0123456789ab", "status": "running", "progress": 0.4, "metrics": None},
        ],
        "http://api:8000",
    )
    rows = text.splitlines()
    base = "http://api:8000/v1/runs/run_abcdef123456"
    assert rows[2] == (
        f"| `run_abcdef123456` | succeeded | 100 | 1.23 | 2.50 | 6.00 | 9 | "
        f"[metrics]({base}) [CSV]({base}/timeseries?format=csv) |"
    )
    assert rows[3] == (
        "| `run_0123456789ab` | running | 40 | - | - | - | - | "
        "[status](http://api:8000/v1/runs/run_0123456789ab) |"
    )
    assert format_runs_markdown([]) == "_no runs yet_"


def test_submit_button_posts_the_session_settings_and_the_panel_lists_the_run(fake_api):
    app, url = fake_api
    dashboard = Dashboard("127.0.0.1", 0, api_url=url, runs_period_s=0.3)
    probe = ProbeClient(f"ws://127.0.0.1:{dashboard.port}")
    try:
        probe.set_value("W4 slider", 2.0)
        probe.wait_for_markdown("W4 100 N/J")
        probe.set_value("Submit run", True)
        probe.wait_for_markdown("submitted run")
        assert len(app.state.runs) == 1
        submitted = SimulationConfig.model_validate(app.state.runs[0]["config"])
        assert submitted.controller.kind == "pid"
        assert submitted.controller.w4 == pytest.approx(100.0)
        table = probe.wait_for_markdown("| succeeded |")
        assert "7.75" in table and "| 42 |" in table
    finally:
        probe.close()
        dashboard.stop()
