"""CPU per request of the dashboard's client of the job API; prints a table, writes JSON.

The dashboard lists runs, keeps tries and reads the class through one
:class:`web.runs.RunsClient`, whose single ``httpx.Client`` all its threads share. The
benchmark compares, side by side in one process, ``GET /v1/runs`` through that client
with the same request through ``httpx.get`` (a new client, and with it a new TLS
context, per call: what the dashboard did before). The API is a small stand-in on
loopback (``http.server`` in a thread, the same JSON body each time), so the figures are
the client's own cost. Rounds alternate the two ways; the table gives the median of the
rounds' CPU per request (``time.process_time``: this process, server thread included)
and the ratio.

Usage: ``python benchmarks/api_client.py [--rounds 7] [--requests 50]
[--out bench-out/api_client.json]`` from the repository root.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from web.runs import RunsClient  # noqa: E402

BODY = json.dumps({"data": [], "count": 0}).encode()


class _Runs(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive, as uvicorn answers

    def do_GET(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(BODY)))
        self.end_headers()
        self.wfile.write(BODY)

    def log_message(self, *args) -> None:
        pass


def cpu_per_request_ms(call, requests: int) -> float:
    """CPU milliseconds of this process per ``call()``, over ``requests`` calls."""
    start = time.process_time()
    for _ in range(requests):
        call()
    return (time.process_time() - start) / requests * 1e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--requests", type=int, default=50, help="requests per way per round")
    parser.add_argument("--out", type=Path, default=ROOT / "bench-out" / "api_client.json")
    args = parser.parse_args(argv)
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Runs)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://127.0.0.1:{server.server_port}"
    shared = RunsClient(url)
    ways = {
        "shared client (RunsClient)": lambda: shared.recent(10),
        "httpx.get per request": lambda: httpx.get(f"{url}/v1/runs", params={"limit": 10}),
    }
    rounds: dict[str, list[float]] = {name: [] for name in ways}
    try:
        for call in ways.values():  # one untimed call each: imports, first connection
            call()
        for _ in range(args.rounds):
            for name, call in ways.items():
                rounds[name].append(cpu_per_request_ms(call, args.requests))
    finally:
        shared.close()
        server.shutdown()
    medians = {name: statistics.median(values) for name, values in rounds.items()}
    shared_ms, per_call_ms = medians.values()
    print(f"{'way':30s} {'CPU ms/request (median of rounds)':>34s}")
    for name, value in medians.items():
        print(f"{name:30s} {value:34.2f}")
    print(f"ratio, per-request client to shared: {per_call_ms / shared_ms:.1f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "load_average": os.getloadavg(),
        "rounds": args.rounds,
        "requests_per_round": args.requests,
        "cpu_ms_per_request": rounds,
        "median_cpu_ms_per_request": medians,
        "ratio_per_call_to_shared": per_call_ms / shared_ms,
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
