"""Helpers shared by the lab notebooks: reach a job API, wait for its work, print tables.

The notebooks call the REST API with httpx themselves; this module only does the
chores around it. ``connect()`` uses the API at ``DDC_API_URL`` (with the key in
``DDC_API_KEY``, if set) or, when that variable is unset, starts a private
``ddc serve`` on a free loopback port with a temporary data dir, and stops it again
on ``close()`` or when Python exits.
"""

from __future__ import annotations

import atexit
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import httpx
import numpy as np

__all__ = ["LabApi", "connect", "print_table", "wait_run", "wait_sweep",
           "error_mm", "FINAL_STATUSES"]

FINAL_STATUSES = ("succeeded", "failed", "cancelled")
PROGRESS_PERIOD_S = 5.0  # the CLI's plain progress period (ddc_core.progress)


class LabApi:
    """An httpx client on a job API, and the ``ddc serve`` process behind it if it is ours.

    Attributes
    ----------
    client : httpx.Client
        ``base_url`` is the API; requests carry ``Authorization: Bearer`` when a key is set.
    url : str
        The API's base URL.
    """

    def __init__(self, url: str, key: str | None = None,
                 process: subprocess.Popen | None = None, data_dir: Path | None = None):
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.url = url
        self.client = httpx.Client(base_url=url, headers=headers, timeout=30.0)
        self._process = process
        self._data_dir = data_dir
        atexit.register(self.close)

    def close(self) -> None:
        """Close the client; stop our own server and delete its temporary data dir.

        Says what it did the first time; later calls (as at exit) do nothing.
        """
        if self.client.is_closed:
            return
        self.client.close()
        print("private ddc serve stopped" if self._process is not None else "API client closed")
        if self._process is not None:
            if self._process.poll() is None:
                self._process.terminate()
                try:
                    self._process.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    self._process.kill()
                    self._process.wait(timeout=10)
            self._process = None
        if self._data_dir is not None:
            shutil.rmtree(self._data_dir, ignore_errors=True)
            self._data_dir = None


def connect(workers: int = 2, timeout_s: float = 300.0) -> LabApi:
    """The API at ``DDC_API_URL``, or a fresh private ``ddc serve`` when it is unset.

    Parameters
    ----------
    workers : int
        Simulation processes of the private server.
    timeout_s : float
        How long to wait for the private server's ``/v1/health``; its first start on a
        machine compiles the solver kernels (10-35 s, more on a busy machine).
    """
    url = os.environ.get("DDC_API_URL")
    if url:
        api = LabApi(url.rstrip("/"), key=os.environ.get("DDC_API_KEY"))
        api.client.get("/v1/health").raise_for_status()
        if api.client.get("/v1/runs", params={"limit": 1}).status_code == 401:
            api.close()
            raise PermissionError(f"the API at {url} refused the key: set DDC_API_KEY to "
                                  "the key your lecturer gave you")
        print(f"API at {api.url}")
        return api
    return _start_private(workers, timeout_s)


def _start_private(workers: int, timeout_s: float) -> LabApi:
    """A ``ddc serve`` of our own; its log (the first start's kernel compiling) is relayed."""
    data_dir = Path(tempfile.mkdtemp(prefix="ddc-lab-"))
    port = _free_port()
    command = [sys.executable, "-m", "ddc_cli", "serve", "--host", "127.0.0.1",
               "--port", str(port), "--data-dir", str(data_dir / "store"),
               "--workers", str(workers), "--dashboard-port", "0", "--log-level", "warning"]
    log_path = data_dir / "server.log"
    # A private loopback server has no keys, whatever the surrounding shell exports.
    env = {k: v for k, v in os.environ.items() if k != "DDC_API_KEYS"}
    with open(log_path, "wb") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    api = LabApi(f"http://127.0.0.1:{port}", process=process, data_dir=data_dir)
    print(f"starting a private ddc serve on port {port}...", flush=True)
    deadline, shown = time.monotonic() + timeout_s, 0
    while True:
        log_text = log_path.read_text(errors="replace")
        print(log_text[shown:], end="", flush=True)
        shown = len(log_text)
        if process.poll() is not None:
            api.close()
            raise RuntimeError(f"ddc serve exited with {process.returncode}:\n"
                               f"{log_text[-2000:]}")
        try:
            if api.client.get("/v1/health", timeout=1.0).status_code == 200:
                if log_text and not log_text.endswith("\n"):
                    print()
                print(f"API at {api.url} (a private ddc serve)")
                return api
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            api.close()
            raise TimeoutError(f"ddc serve did not answer within {timeout_s:g} s:\n"
                               f"{log_text[-2000:]}")
        time.sleep(0.2)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _poll(fetch: Callable[[], dict], done: Callable[[dict], bool],
          describe: Callable[[dict], str], timeout_s: float, interval_s: float) -> dict:
    """Wait for ``done(fetch())``; print the outcome, and a line at most every
    PROGRESS_PERIOD_S meanwhile, so a saved notebook keeps one line per short wait."""
    start = last_shown = time.monotonic()
    deadline = start + timeout_s
    while True:
        item = fetch()
        line = describe(item)
        now = time.monotonic()
        if done(item) or now - last_shown >= PROGRESS_PERIOD_S:
            print(f"{line} ({now - start:.1f} s)", flush=True)
            last_shown = now
        if done(item):
            return item
        if time.monotonic() > deadline:
            raise TimeoutError(f"not finished after {timeout_s:g} s: {line}")
        time.sleep(interval_s)


def wait_sweep(client: httpx.Client, sweep_id: str, timeout_s: float = 300.0,
               interval_s: float = 0.5) -> dict:
    """Poll ``GET /v1/sweeps/{id}`` until every point is final; print progress as it moves."""
    return _poll(lambda: client.get(f"/v1/sweeps/{sweep_id}").raise_for_status().json(),
                 lambda s: s["finished"] == s["total"],
                 lambda s: f"sweep {sweep_id}: {s['finished']}/{s['total']} finished",
                 timeout_s, interval_s)


def wait_run(client: httpx.Client, run_id: str, timeout_s: float = 300.0,
             interval_s: float = 0.25) -> dict:
    """Poll ``GET /v1/runs/{id}`` until the run is final; print status and progress."""
    return _poll(lambda: client.get(f"/v1/runs/{run_id}").raise_for_status().json(),
                 lambda r: r["status"] in FINAL_STATUSES,
                 lambda r: f"run {run_id}: {r['status']} {100 * r['progress']:.0f} %",
                 timeout_s, interval_s)


def error_mm(timeseries: dict[str, Any]) -> np.ndarray:
    """The tracking error x - x_ref in mm of a time series (library arrays or API lists)."""
    return 1e3 * (np.asarray(timeseries["x_m"]) - np.asarray(timeseries["x_ref_m"]))


def print_table(columns: Sequence[tuple[str, str]], rows: Sequence[Sequence[Any]],
                title: str | None = None) -> None:
    """Print rows as a Markdown table; ``columns`` are (header, format spec) pairs."""
    if title:
        print(title)
    cells = [[format(value, spec) for value, (_, spec) in zip(row, columns, strict=True)]
             for row in rows]
    widths = [max([len(header)] + [len(r[i]) for r in cells])
              for i, (header, _) in enumerate(columns)]
    print("| " + " | ".join(h.ljust(w) for (h, _), w in zip(columns, widths, strict=True)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in cells:
        print("| " + " | ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) + " |")
