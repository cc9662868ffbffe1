"""``ddc serve`` wiring: lazy registration, settings errors, a real start through `ddc`."""

from __future__ import annotations

import subprocess
import sys
import time

import httpx

from tests.support.server_process import free_port


def run_cli(*args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          timeout=timeout_s)


def test_core_cli_imports_no_web_stack():
    probe = ("import sys, ddc_cli as c; c.build_parser(); "
             "print(sorted(m for m in sys.modules if m.split('.')[0] in "
             "('fastapi', 'uvicorn', 'starlette', 'server.app')))")
    result = run_cli("-c", probe)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_bad_settings_exit_2_naming_the_field(tmp_path):
    result = run_cli("-m", "ddc_cli", "serve", "--workers", "0", "--data-dir",
                     str(tmp_path))
    assert result.returncode == 2 and "workers: Input should be greater than or equal to 1" in result.stderr
    result = run_cli("-m", "ddc_cli", "serve", "--executor", "ray://x", "--data-dir",
                     str(tmp_path))
    assert result.returncode == 2 and "executor" in result.stderr


def test_ddc_serve_answers_and_stops(tmp_path):
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "ddc_cli", "serve", "--port", str(port), "--data-dir",
         str(tmp_path / "data"), "--workers", "1", "--dashboard-port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=1)
                break
            except httpx.HTTPError:
                assert time.monotonic() < deadline and process.poll() is None
                time.sleep(0.1)
        assert health.json()["status"] == "ok"
        assert (tmp_path / "data" / "ddc.sqlite3").is_file()
    finally:
        process.terminate()
        output, _ = process.communicate(timeout=30)
    # uvicorn shuts down cleanly, then re-raises the SIGTERM it caught.
    assert "Application shutdown complete" in output
    assert process.returncode in (0, -15), output
