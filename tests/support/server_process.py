"""Run the API as a real subprocess on a free loopback port (tests, benchmarks).

``with ServerProcess(data_dir) as server: loopback.get(server.url + "/v1/health")``.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.support.loopback import loopback

__all__ = ["ServerProcess", "free_port", "wait_run"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def keyed_with_dashboard(folder: Path, key_file: str) -> tuple[ServerProcess, int]:
    """A one-worker server in ``folder`` (not started) with ``key_file`` as its key file's
    text and its dashboard on a free port: the server and that port."""
    keys = folder / "keys.txt"
    keys.write_text(key_file)
    port = free_port()
    server = ServerProcess(
        folder / "data",
        args=["--dashboard-port", str(port), "--workers", "1"],
        env={"DDC_API_KEYS": str(keys)},
    )
    return server, port


class ServerProcess:
    """``python -m server`` on 127.0.0.1 with ``data_dir``, extra flags and ``DDC_*`` env.

    Parameters
    ----------
    data_dir : Path
        The store folder (reuse it to restart on the same data).
    args : list of str
        More ``ddc serve`` flags (``--workers 1``, ``--executor dask://...``).
    env : dict
        Extra environment (``DDC_API_KEYS`` and friends).
    port : int, optional
        Default: a free port.
    """

    def __init__(
        self,
        data_dir: Path,
        args: list[str] | None = None,
        env: dict[str, str] | None = None,
        port: int | None = None,
    ):
        self.data_dir = Path(data_dir)
        self.args = list(args or [])
        self.env = dict(env or {})
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.process: subprocess.Popen | None = None
        self.log_path = self.data_dir.parent / f"{self.data_dir.name}-server-{self.port}.log"

    @property
    def pid(self) -> int:
        """The server's process id."""
        return self.process.pid

    def start(self, timeout_s: float = 60.0) -> ServerProcess:
        """Start and wait until ``/v1/health`` answers."""
        root = Path(__file__).resolve().parents[2]
        env = {**os.environ, "PYTHONPATH": str(root), **self.env}
        command = [
            sys.executable,
            "-m",
            "ddc_cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
            "--dashboard-port",
            "0",
            "--log-level",
            "warning",
            *self.args,
        ]
        self.data_dir.parent.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path, "ab")
        self.process = subprocess.Popen(
            command, cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT
        )
        log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(
                    f"server exited with {self.process.returncode}:\n"
                    f"{self.log_path.read_text()[-3000:]}"
                )
            try:
                if loopback.get(self.url + "/v1/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise TimeoutError(f"server did not answer within {timeout_s} s")

    def kill(self) -> None:
        """SIGKILL the server (a crash: no shutdown code runs)."""
        if self.process and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(timeout=10)

    def stop(self, timeout_s: float = 15.0) -> None:
        """SIGTERM (graceful), SIGKILL if it hangs."""
        if self.process and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()

    def __enter__(self) -> ServerProcess:
        """Start unless ``start()`` already did (``with ServerProcess(...).start():``)."""
        return self if self.process is not None else self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_run(
    client: httpx.Client,
    run_id: str,
    until=("succeeded", "failed", "cancelled"),
    timeout_s: float = 60.0,
    check=None,
) -> dict:
    """Poll ``GET /v1/runs/{run_id}`` until its status is in ``until`` (and ``check(run)``).

    Returns
    -------
    dict : the run as last seen.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        run = client.get(f"/v1/runs/{run_id}").raise_for_status().json()
        if run["status"] in until and (check is None or check(run)):
            return run
        if time.monotonic() > deadline:
            raise TimeoutError(f"run {run_id} still {run['status']} after {timeout_s} s: {run}")
        time.sleep(0.05)
