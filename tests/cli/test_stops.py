"""Ctrl-C and SIGTERM end ``ddc`` commands cleanly: one line, no traceback, no child left."""

from __future__ import annotations

import signal
import socket

import pytest

from ddc_cli import main
from ddc_core import stops
from tests.support.loopback import loopback

from .terminal import Terminal, descendants, still_running

START_S = 120  # liveness bounds for a loaded machine, not speed targets
STOP_S = 30


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def api_url(text: str) -> str:
    line = next(x for x in text.splitlines() if x.startswith("API http://"))
    return line.split()[1]


def serve(tmp_path, *flags: str) -> Terminal:
    return Terminal(
        "serve", "--port", "0", "--data-dir", str(tmp_path / "data"), "--workers", "1", *flags
    )


@pytest.mark.slow
def test_ctrl_c_on_serve_exits_130_without_traceback_or_children(tmp_path):
    with serve(tmp_path, "--dashboard-port", "0") as term:
        assert term.wait_for("API http://", START_S), term.text
        assert loopback.get(api_url(term.text) + "/v1/health", timeout=10).status_code == 200
        children = descendants(term.pid)
        assert children, "the local worker pool should be running"
        term.ctrl_c()
        assert term.wait(STOP_S) == 130, term.text
        assert "Traceback" not in term.text and "KeyboardInterrupt" not in term.text, term.text
        assert term.text.rstrip().endswith("ddc: stopped by SIGINT"), term.text
        assert still_running(children, STOP_S) == []


@pytest.mark.slow
def test_serve_prints_the_real_api_and_dashboard_urls_and_both_answer(tmp_path):
    dashboard_port = free_port()
    with serve(tmp_path, "--dashboard-port", str(dashboard_port)) as term:
        assert term.wait_for("dashboard http://", START_S), term.text
        url = api_url(term.text)
        assert url.startswith("http://127.0.0.1:") and not url.endswith(":0"), url
        assert f"API {url} (docs /docs)" in term.text
        assert loopback.get(url + "/v1/health", timeout=10).status_code == 200
        assert loopback.get(url + "/docs", timeout=10).status_code == 200
        dashboard = f"http://127.0.0.1:{dashboard_port}"
        assert f"dashboard {dashboard}" in term.text, term.text
        assert loopback.get(dashboard, timeout=10).status_code == 200
        term.signal(signal.SIGTERM)
        assert term.wait(STOP_S) == 143, term.text
        assert "Traceback" not in term.text, term.text


def reproduce(tmp_path) -> Terminal:
    return Terminal("reproduce", "--quick", "--workers", "2", "--out", str(tmp_path / "report"))


def wait_for_pool(term: Terminal, needle: str = "%") -> list:
    """The command's processes once ``needle`` shows (default: the progress bar's) and its
    pool's two workers run (forkserver, resource tracker, 2 workers)."""
    assert term.wait_for(needle, START_S), term.text
    for _ in range(200):
        children = descendants(term.pid)
        if len(children) >= 4:
            return children
        term.wait(0.1)
    raise AssertionError(f"no pool of 2 workers below {term.pid}: {children}")


@pytest.mark.slow
def test_sigterm_to_reproduce_leaves_no_child_process(tmp_path):
    with reproduce(tmp_path) as term:
        children = wait_for_pool(term)
        term.signal(signal.SIGTERM)  # the command alone, as timeout(1) or systemd send it
        assert term.wait(STOP_S) == 143, term.text
        assert still_running(children, STOP_S) == [], [c.pid for c in children]
        assert "Traceback" not in term.text, term.text
        assert term.text.splitlines()[-1].strip() == "ddc: stopped by SIGTERM", term.text


@pytest.mark.slow
def test_ctrl_c_in_reproduce_is_one_line(tmp_path):
    with reproduce(tmp_path) as term:
        children = wait_for_pool(term)
        term.ctrl_c()
        assert term.wait(STOP_S) == 130, term.text
        assert "Traceback" not in term.text and "KeyboardInterrupt" not in term.text, term.text
        assert term.text.splitlines()[-1].strip() == "ddc: stopped by SIGINT", term.text
        assert still_running(children, STOP_S) == []


@pytest.mark.slow
def test_sigterm_to_calibrate_leaves_no_child_process(tmp_path):
    targets = tmp_path / "rig.csv"
    targets.write_text("controller.w4,target.p_used_kw\n0,5.0\n75,2.0\n25,3.0\n")
    fit = ["--fit", "system.bulk_modulus_pa=0.5e9:1.5e9", "--plant", "hydraulic"]
    with Terminal("calibrate", "--targets", str(targets), *fit, "--workers", "2") as term:
        children = wait_for_pool(term, needle="")
        term.signal(signal.SIGTERM)
        assert term.wait(STOP_S) == 143, term.text
        assert still_running(children, STOP_S) == [], [c.pid for c in children]
        assert "Traceback" not in term.text, term.text
        assert term.text.splitlines()[-1].strip() == "ddc: stopped by SIGTERM", term.text


@pytest.mark.slow
def test_ctrl_c_on_dashboard_is_one_line_and_exit_130():
    port = free_port()
    with Terminal("dashboard", "--port", str(port)) as term:
        assert term.wait_for(f"ddc dashboard on http://127.0.0.1:{port}", START_S), term.text
        assert loopback.get(f"http://127.0.0.1:{port}", timeout=10).status_code == 200
        term.ctrl_c()
        assert term.wait(STOP_S) == 130, term.text
        assert "Traceback" not in term.text, term.text
        assert term.text.rstrip().endswith("ddc: stopped by SIGINT"), term.text


def test_main_in_process_gives_back_the_callers_signal_handlers(capsys):
    before = {sig: signal.getsignal(sig) for sig in stops.STOP_SIGNALS}
    assert main(["simulate", "--duration", "0.2", "--no-progress"]) == 0
    assert {sig: signal.getsignal(sig) for sig in stops.STOP_SIGNALS} == before
    assert stops.received() is None


def test_a_stop_names_its_signal_and_the_shells_exit_status():
    assert (stops.Stopped(signal.SIGINT).exit_code, stops.Stopped(signal.SIGTERM).exit_code) == (
        130,
        143,
    )
    assert stops.Stopped(signal.SIGTERM).line == "stopped by SIGTERM"


def test_a_forked_child_keeps_pythons_default_stops():
    import os

    previous = stops.install()
    try:
        pid = os.fork()
        if pid == 0:  # the child: SIGTERM must end it as by default, not raise Stopped
            try:
                signal.raise_signal(signal.SIGTERM)
            finally:
                os._exit(3)
        _, status = os.waitpid(pid, 0)
    finally:
        stops.restore(previous)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGTERM


@pytest.mark.slow
def test_ctrl_c_in_a_long_simulate_ends_the_bar_then_one_line(tmp_path):
    command = ["simulate", "--controller", "mpc1", "--solver", "de", "--duration", "30"]
    with Terminal(*command, cwd=tmp_path) as term:
        assert term.wait_for("ETA", START_S), term.text  # the bar, with its ETA
        term.ctrl_c()
        assert term.wait(STOP_S) == 130, term.text
        assert "Traceback" not in term.text, term.text
        lines = term.text.replace("\r\n", "\n").split("\n")
        assert [x for x in lines if x.strip()][-1] == "ddc: stopped by SIGINT", term.text
        assert "simulate [" in term.text


def test_service_urls_name_an_address_a_browser_here_opens():
    from server.cli import service_url

    assert service_url("127.0.0.1", 8000) == "http://127.0.0.1:8000"
    assert service_url("0.0.0.0", 8000) == "http://127.0.0.1:8000"
    assert service_url("::", 8000) == "http://[::1]:8000"
    assert service_url("10.1.2.3", 9) == "http://10.1.2.3:9"
