"""``ddc dashboard``: flags, the runner, and no web imports in ddc_core at import time."""

import re
import subprocess
import sys
import threading
import time

from ddc_cli import build_parser, main
from tests.support.dashboard_probe import ProbeClient
from web.cli import classroom_options, run_dashboard


def test_importing_the_cli_loads_neither_web_nor_viser():
    code = (
        "import sys, ddc_cli; ddc_cli.build_parser(); "
        "print('web.app' in sys.modules, 'viser' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["False", "False"]


def test_dashboard_flags_and_defaults():
    args = build_parser().parse_args(["dashboard"])
    assert (args.host, args.port, args.api_url) == ("127.0.0.1", 8080, None)
    assert classroom_options(args)["max_sessions"] == 16
    args = build_parser().parse_args(
        ["dashboard", "--port", "9001", "--api-url", "http://127.0.0.1:8000", "--max-sessions", "3"]
    )
    assert (args.port, args.api_url, args.max_sessions) == (9001, "http://127.0.0.1:8000", 3)


def test_bad_flags_exit_2_naming_the_flag(capsys):
    assert main(["dashboard", "--port", "70000"]) == 2
    assert "--port: must be 0..65535" in capsys.readouterr().err
    assert main(["dashboard", "--max-sessions", "0"]) == 2
    assert "--max-sessions: must be 1..1000" in capsys.readouterr().err


def test_runner_serves_until_stopped(capsys):
    args = build_parser().parse_args(["dashboard", "--port", "0", "--max-sessions", "1"])
    stop = threading.Event()
    result = {}
    thread = threading.Thread(target=lambda: result.update(rc=run_dashboard(args, stop)))
    thread.start()
    try:
        url = None
        end = time.monotonic() + 30
        while url is None and time.monotonic() < end:
            found = re.search(
                r"on (http://\S+) \(job API: not connected\)", capsys.readouterr().out
            )
            url = found.group(1) if found else None
            time.sleep(0.05)
        assert url is not None
        probe = ProbeClient(url.replace("http://", "ws://"))
        assert "Job API not connected" in probe.wait_for_markdown("not connected")
        probe.close()
    finally:
        stop.set()
        thread.join(timeout=30)
    assert result == {"rc": 0}


def test_max_sessions_comes_from_ddc_max_sessions_and_a_bad_one_names_it(monkeypatch, capsys):
    monkeypatch.setenv("DDC_MAX_SESSIONS", "30")
    for command in (["dashboard"], ["serve"]):
        assert classroom_options(build_parser().parse_args(command))["max_sessions"] == 30
    args = build_parser().parse_args(["serve", "--max-sessions", "12"])
    assert classroom_options(args)["max_sessions"] == 12  # the flag wins
    monkeypatch.setenv("DDC_MAX_SESSIONS", "lots")
    assert main(["dashboard"]) == 2
    assert "DDC_MAX_SESSIONS: must be a whole number 1..1000, got 'lots'" in capsys.readouterr().err
