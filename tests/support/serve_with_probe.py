"""Run ``server.cli.run_serve`` with a probing sidecar, then stop it with SIGTERM.

``python -m tests.support.serve_with_probe DATA_DIR``: serves on ``--port 0``; the
sidecar gets the settings, waits until the API answers on the port it was handed,
submits one run, prints ``sidecar port PORT STATUS`` and sends this process SIGTERM.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

import httpx

from server.cli import add_serve_args, run_serve
from tests.support.loopback import loopback


class ProbingSidecar:
    """A sidecar that checks the API on the port it is given, then stops the server."""

    def __init__(self, settings):
        self.port = settings.port
        threading.Thread(target=self._probe, daemon=True).start()

    def _probe(self) -> None:
        url = f"http://127.0.0.1:{self.port}"
        while True:
            try:
                loopback.get(url + "/v1/health", timeout=1)
                break
            except httpx.HTTPError:
                pass
        status = loopback.post(url + "/v1/runs", json={"duration_s": 1}).status_code
        print("sidecar port", self.port, status, flush=True)
        os.kill(os.getpid(), signal.SIGTERM)

    def stop(self) -> None:
        print("sidecar stopped", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    add_serve_args(parser)
    args = parser.parse_args(
        ["--port", "0", "--data-dir", sys.argv[1], "--workers", "1", "--log-level", "warning"]
    )
    raise SystemExit(run_serve(args, sidecar=ProbingSidecar))
