"""``ddc serve`` wiring: lazy registration, one-line start errors, ports, a clean stop."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from tests.support.loopback import loopback
from tests.support.server_process import ServerProcess, free_port


def run_cli(
    *args: str, timeout_s: float = 60, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={**os.environ, **(env or {})},
    )


def serve(
    tmp_path, *flags: str, timeout_s: float = 60, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    return run_cli(
        "-m",
        "ddc_cli",
        "serve",
        "--data-dir",
        str(tmp_path / "data"),
        "--workers",
        "1",
        "--dashboard-port",
        "0",
        *flags,
        timeout_s=timeout_s,
        env=env,
    )


def one_line_error(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = [x for x in result.stderr.splitlines() if x.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_core_cli_imports_no_web_stack():
    probe = (
        "import sys, ddc_cli as c; c.build_parser(); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('fastapi', 'uvicorn', 'starlette', 'server.app')))"
    )
    result = run_cli("-c", probe)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_bad_settings_exit_2_naming_the_field(tmp_path):
    one_line_error(serve(tmp_path, "--workers", "0"), "workers", "greater than or equal to 1")
    one_line_error(serve(tmp_path, "--executor", "ray://x"), "executor", "tls://")


@pytest.mark.slow  # waits out the Dask connect timeout
def test_unreachable_scheduler_exits_2_with_one_line(tmp_path):
    port = free_port()
    one_line_error(
        serve(
            tmp_path,
            "--executor",
            f"dask://127.0.0.1:{port}",
            env={"DDC_DASK_CONNECT_TIMEOUT_S": "0.5"},
        ),
        "executor",
        "cannot reach the Dask scheduler",
        str(port),
    )
    one_line_error(
        serve(tmp_path, "--executor", f"tls://127.0.0.1:{port}"),
        "executor",
        "TLS settings",
        "CA_FILE",
    )


@pytest.mark.slow  # real servers
def test_busy_ports_exit_2_naming_the_flag(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        one_line_error(serve(tmp_path, "--port", str(port)), f"--port {port}")
        result = run_cli(
            "-m",
            "ddc_cli",
            "serve",
            "--data-dir",
            str(tmp_path / "data"),
            "--workers",
            "1",
            "--port",
            "0",
            "--dashboard-port",
            str(port),
        )
        one_line_error(result, f"--dashboard-port {port}")


def test_corrupt_database_is_one_line_naming_the_file(tmp_path):
    (tmp_path / "data").mkdir()
    db = tmp_path / "data" / "ddc.sqlite3"
    db.write_bytes(b"SQLite format 3\x00" + b"\x07" * 4096)
    one_line_error(serve(tmp_path), str(db))


@pytest.mark.slow  # real servers
def test_port_0_hands_the_sidecar_the_bound_port_and_sigterm_stops_cleanly(tmp_path):
    result = run_cli("-m", "tests.support.serve_with_probe", str(tmp_path / "data"), timeout_s=90)
    assert "sidecar port" in result.stdout, result.stdout + result.stderr
    port = int(result.stdout.split("sidecar port")[1].split()[0])
    assert port > 0 and "202" in result.stdout and "sidecar stopped" in result.stdout
    assert result.returncode == 143, result.stderr  # 128 + SIGTERM, as shells expect
    assert "leaked semaphore" not in result.stderr and "Traceback" not in result.stderr
    wal = tmp_path / "data" / "ddc.sqlite3-wal"
    assert not wal.exists() or wal.stat().st_size == 0  # checkpointed on the way out


@pytest.mark.slow  # real servers
def test_non_loopback_without_keys_warns_and_docs_work_offline(tmp_path):
    with ServerProcess(
        tmp_path / "data",
        ["--workers", "1", "--host", "0.0.0.0", "--allow-keyless", "--log-level", "warning"],
    ) as server:
        docs = loopback.get(server.url + "/docs")
        assert docs.status_code == 200 and "/docs/static/swagger-ui-bundle.js" in docs.text
        assert "cdn" not in docs.text.lower()
        bundle = loopback.get(server.url + "/docs/static/swagger-ui-bundle.js")
        assert bundle.status_code == 200 and len(bundle.content) > 100_000
        time.sleep(0.2)
    assert "without API keys" in server.log_path.read_text()


@pytest.mark.slow  # real servers
def test_a_second_server_on_one_data_dir_exits_2_naming_the_holder(tmp_path):
    with ServerProcess(tmp_path / "data", ["--workers", "1"]) as first:
        second = serve(tmp_path, "--port", "0")
        one_line_error(second, "in use by another ddc serve", f"pid {first.pid}")
        assert loopback.get(first.url + "/v1/health").status_code == 200
    again = ServerProcess(tmp_path / "data", ["--workers", "1"]).start()  # released at exit
    again.stop()


@pytest.mark.slow  # real servers
def test_workers_shut_down_while_starting_leave_no_traceback(tmp_path):
    # A server that fails right after creating its pool (a busy dashboard port) shuts the
    # slots down while their processes may still be starting.
    script = (
        "import sys; from pathlib import Path; from server.store import Store; "
        "from server.local_workers import LocalWorkers; "
        "LocalWorkers(Store(Path(sys.argv[1])), 2).shutdown()"
    )
    for attempt in range(3):
        result = run_cli("-c", script, str(tmp_path / f"db{attempt}.sqlite3"))
        assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
