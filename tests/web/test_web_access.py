"""Who may use the dashboard: API keys per session and the websocket's Origin.

The keys run against the real job API (``python -m ddc_cli serve`` with
``DDC_API_KEYS``, uvicorn, SQLite), with its dashboard sidecar and with a standalone
dashboard pointed at it (``ddc dashboard --api-url``).
"""

import time

import httpx
import pytest

from tests.support.dashboard_probe import ProbeClient, wait_until
from tests.support.loopback import loopback
from tests.support.server_process import keyed_with_dashboard
from web.app import Dashboard

pytestmark = pytest.mark.slow  # a real job API with keys beside real dashboards

KEY_A, KEY_B = "key-alpha-0123456789", "key-bravo-9876543210"


@pytest.fixture(scope="module")
def api_with_keys(tmp_path_factory):
    """The job API with two keys and its dashboard sidecar on a free port."""
    root = tmp_path_factory.mktemp("keys")
    server, dashboard_port = keyed_with_dashboard(root, f"# two students\n{KEY_A}\n{KEY_B}\n")
    server.start(timeout_s=300)  # a first start compiles the numba kernels
    try:
        wait_until(lambda: _listening(dashboard_port), timeout_s=90, what="dashboard sidecar")
        yield server, dashboard_port
    finally:
        server.stop()


def _listening(port):
    try:
        return loopback.get(f"http://127.0.0.1:{port}/", timeout=1).status_code == 200
    except httpx.HTTPError:
        return False


def _runs(server, key):
    answer = loopback.get(f"{server.url}/v1/runs", headers={"Authorization": f"Bearer {key}"})
    return answer.raise_for_status().json()["data"]


def _probe(port, **kwargs):
    probe = ProbeClient(f"ws://127.0.0.1:{port}", **kwargs)
    probe.wait_for_gui("Submit run", timeout_s=30)
    return probe


def _check_keys_per_session(server, port):
    before_a, before_b = len(_runs(server, KEY_A)), len(_runs(server, KEY_B))
    keyless, student_a, student_b = _probe(port), _probe(port), _probe(port)
    try:
        # Without a key: the table asks for one and a submit is refused, nothing stored.
        keyless.wait_for_markdown("enter your API key", timeout_s=20)
        keyless.set_value("Submit run", True)
        assert "needs a key" in keyless.wait_for_markdown("not submitted")
        # A wrong key reads "key refused", not "not reachable".
        student_a.set_value("API key", "not-a-key")
        student_a.set_value("Use key", True)
        assert "key refused" in student_a.wait_for_markdown("key refused")
        # Each student's own key: runs are submitted and listed as that key only.
        for probe, key in ((student_a, KEY_A), (student_b, KEY_B)):
            probe.set_value("API key", key)
            probe.set_value("Use key", True)
            probe.wait_for_markdown(f"key accepted (ending `{key[-4:]}`)")
        student_a.set_value("Submit run", True)
        run_id = student_a.wait_for_markdown("submitted run").split("`")[1]
        assert [r["id"] for r in _runs(server, KEY_A)][0] == run_id
        assert len(_runs(server, KEY_A)) == before_a + 1
        assert len(_runs(server, KEY_B)) == before_b
        assert f"`{run_id}`" in student_a.wait_for_markdown(f"`{run_id}`", timeout_s=20)
        time.sleep(1.0)
        assert student_b.markdown_containing(run_id) is None
        assert keyless.markdown_containing(run_id) is None
    finally:
        for probe in (keyless, student_a, student_b):
            probe.close()


def test_under_ddc_serve_each_session_uses_the_key_its_user_enters(api_with_keys):
    server, port = api_with_keys
    _check_keys_per_session(server, port)


def test_a_standalone_dashboard_uses_the_key_its_user_enters(api_with_keys):
    server, _ = api_with_keys
    dashboard = Dashboard("127.0.0.1", 0, api_url=server.url, runs_period_s=0.5)
    try:
        _check_keys_per_session(server, dashboard.port)
    finally:
        dashboard.stop()


def test_the_api_is_polled_once_per_period_whatever_the_number_of_sessions(api_with_keys):
    server, _ = api_with_keys
    dashboard = Dashboard("127.0.0.1", 0, api_url=server.url, runs_period_s=0.5)
    probes = []
    try:
        probes = [_probe(dashboard.port) for _ in range(6)]
        wait_until(lambda: len(dashboard.sessions) == 6, what="six sessions")
        poller = dashboard.runs_poller
        start, t0 = poller.requests, time.monotonic()
        time.sleep(3.0)
        rounds = (time.monotonic() - t0) / 0.5
        # Six keyless sessions share one key (none): one request per round, not six.
        assert poller.requests - start <= rounds + 2
    finally:
        for probe in probes:
            probe.close()
        dashboard.stop()


def test_websockets_from_foreign_origins_are_refused():
    dashboard = Dashboard("127.0.0.1", 0, allow_origins=["https://lms.example.edu"])
    own = f"http://127.0.0.1:{dashboard.port}"
    try:
        foreign = ProbeClient(f"ws://127.0.0.1:{dashboard.port}", origin="https://evil.example.com")
        assert foreign.closed.wait(10) and foreign.close_code == 1008
        assert dashboard.origin_policy.refused == 1
        assert "Submit run" not in foreign.gui  # never connected at its handshake
        for origin in (own, "https://lms.example.edu", None):
            probe = _probe(dashboard.port, origin=origin)
            probe.close()
        time.sleep(0.5)
        assert not dashboard.sessions and dashboard.origin_policy.refused == 1
    finally:
        dashboard.stop()


def test_bad_allow_origin_and_idle_timeout_flags_exit_2_naming_the_flag(capsys):
    from ddc_cli import main

    assert main(["dashboard", "--allow-origin", "lms.example.edu"]) == 2
    assert "--allow-origin: must look like https://host[:port]" in capsys.readouterr().err
    assert main(["dashboard", "--idle-timeout", "0"]) == 2
    assert "--idle-timeout: must be 0.0167..1440 min, got 0" in capsys.readouterr().err
