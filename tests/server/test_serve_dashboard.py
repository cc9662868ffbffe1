"""``ddc serve`` end to end: API and dashboard in one process, with API keys.

The dashboard's runs panel submits through the real job API as the key file's first key,
and that key (and no other) sees the run.
"""

from __future__ import annotations

import socket
import time

import httpx

from tests.support.dashboard_probe import ProbeClient, wait_until
from tests.support.server_process import ServerProcess, free_port


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


def test_dashboard_submits_through_the_api_as_the_first_key(tmp_path):
    keys = tmp_path / "keys.txt"
    keys.write_text("# lab keys\nteacher-key-0123456789\nstudent-key-9876543210\n")
    dashboard_port = free_port()
    server = ServerProcess(tmp_path / "data", ["--workers", "1", "--dashboard-port",
                                               str(dashboard_port)],
                           env={"DDC_API_KEYS": str(keys)}).start()
    try:
        wait_until(lambda: _listening(dashboard_port), 60, "dashboard listening")
        probe = ProbeClient(f"ws://127.0.0.1:{dashboard_port}")
        try:
            probe.wait_for_markdown("no runs yet")   # the panel listed runs with its key
            probe.set_value("Submit run", True)
            probe.wait_for_markdown("submitted run")
        finally:
            probe.close()
        teacher = {"Authorization": "Bearer teacher-key-0123456789"}
        student = {"Authorization": "Bearer student-key-9876543210"}
        end = time.monotonic() + 30
        while time.monotonic() < end:
            runs = httpx.get(f"{server.url}/v1/runs", headers=teacher).json()["data"]
            if runs:
                break
            time.sleep(0.1)
        assert len(runs) == 1 and "config" not in runs[0]  # lists give summaries
        shown = httpx.get(f"{server.url}/v1/runs/{runs[0]['id']}", headers=teacher).json()
        assert shown["config"]["controller"]["kind"] == "pid"
        assert httpx.get(f"{server.url}/v1/runs", headers=student).json()["data"] == []
        assert httpx.get(f"{server.url}/v1/runs").status_code == 401
    finally:
        server.stop()
