"""A class of 30 on one ``ddc serve --max-sessions 30``: headless protocol clients."""

import re
import time

import pytest

from tests.support.dashboard_probe import ProbeClient, wait_until
from tests.support.server_process import ServerProcess, free_port

pytestmark = pytest.mark.slow

_T = re.compile(r"\*\*t\*\*\s+([0-9.]+) s")


def sim_time(probe: ProbeClient) -> float:
    """The simulated time the tab's readout shows now (-1 before the first)."""
    found = probe.markdown_containing("**e_rms**")
    match = _T.search(found) if found else None
    return float(match.group(1)) if match else -1.0


def join(url: str) -> ProbeClient:
    probe = ProbeClient(url)
    probe.wait_for_gui("Submit run", timeout_s=120)
    # Report a software renderer, as a lab PC without a GPU: the scene once a second.
    probe.report_page("SwiftShader")
    return probe


def test_ddc_serve_max_sessions_30_runs_30_live_tabs_and_queues_the_31st(tmp_path):
    port = free_port()
    server = ServerProcess(
        tmp_path / "data", args=["--dashboard-port", str(port), "--max-sessions", "30"]
    )
    server.start(timeout_s=300)  # a first start compiles the numba kernels
    url = f"ws://127.0.0.1:{port}"
    tabs: list[ProbeClient] = []
    try:
        wait_until(lambda: _accepts(url), timeout_s=120, what="dashboard listening")
        tabs = [join(url) for _ in range(30)]
        # All 30 live: every readout's clock moves on.
        wait_until(lambda: all(sim_time(p) > 0 for p in tabs), 120, "30 readouts")
        before = [sim_time(p) for p in tabs]
        wait_until(
            lambda: all(sim_time(p) > t for p, t in zip(tabs, before, strict=True)),
            120,
            "30 clocks moving",
        )
        # The 31st and 32nd wait, each told its place in line.
        extra = [ProbeClient(url), ProbeClient(url)]
        tabs += extra
        assert "number 1 in line" in extra[0].wait_for_markdown("Dashboard full", 60)
        wait_until(
            lambda: extra[1].markdown_containing("number 2 in line (2 waiting)") is not None,
            60,
            "second in line",
        )
        extra[0].wait_for_markdown("number 1 in line (2 waiting)", 60)
        # One student leaves: the 31st joins by itself, the 32nd moves up.
        tabs[0].close()
        extra[0].wait_for_gui("Submit run", timeout_s=120)
        extra[1].wait_for_markdown("number 1 in line (1 waiting)", 60)
        wait_until(lambda: sim_time(extra[0]) > 0, 120, "the 31st tab live")
    finally:
        for probe in tabs:
            probe.close()
        server.stop()


def _accepts(url: str) -> bool:
    try:
        ProbeClient(url, send_camera=False).close()
    except OSError:
        return False
    time.sleep(0.2)
    return True
