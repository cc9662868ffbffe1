"""What the job API's bounds cost a neighbour: health latency under a big sweep and 300 streams.

Each scenario runs on a fresh server (2 local workers, loopback) while a prober asks
``/v1/health`` every 50 ms on its own connection:

- **sweep**: one 2,000-point sweep over a base with a 50,000-sample trajectory
  (``controller.w4`` grid, 0.1 s runs), answered 202, then cancelled whole; the answer
  time and health p50 / p99 during it (target: answered within 2 s, health p99 <= 100 ms;
  the baseline gets 200 points, its check being O(points x base));
- **streams**: 300 ``/events`` streams held open on one long run for 10 s; health p50 /
  p99 meanwhile (target p99 <= 100 ms);
- **idle**: health p50 / p99 over 10 s with nothing else going on, for comparison.

With ``--baseline REF`` (default ``main``) every scenario runs on that commit's server
too, just before this tree's (``benchmarks/baseline.py``), so both see the same machine.

Usage: ``python benchmarks/bounds.py [--out benchmarks/results/bounds.json]`` from the
repository root. The verdicts are computed from the figures; the 1-minute load average
before and after is recorded beside them.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from tests.support.server_process import ServerProcess  # noqa: E402

TARGETS = {"sweep_answer_s": 2.0, "health_p99_ms": 100.0}
LONG_RUN = {
    "plant": {"kind": "hydraulic", "step_s": 1e-6},
    "duration_s": 60,
    "trajectory": {"segments": [{"duration_s": 60, "target_m": 0.0}]},
}


class Prober:
    """Asks ``/v1/health`` every 50 ms; :meth:`figures` gives p50 / p99 in ms."""

    def __init__(self, url: str):
        self.url, self.latencies = url, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        with httpx.Client(base_url=self.url, timeout=30) as client:
            while not self._stop.wait(0.05):
                t0 = time.perf_counter()
                client.get("/v1/health").raise_for_status()
                self.latencies.append(time.perf_counter() - t0)

    def figures(self) -> dict:
        self._stop.set()
        self._thread.join(timeout=30)
        ms = np.array(self.latencies) * 1e3
        return {
            "health_probes": len(ms),
            "health_p50_ms": float(np.percentile(ms, 50)),
            "health_p99_ms": float(np.percentile(ms, 99)),
        }


def idle(server: ServerProcess, seconds: float = 10.0) -> dict:
    prober = Prober(server.url)
    time.sleep(seconds)
    return prober.figures()


def sweep(server: ServerProcess, points: int = 2000) -> dict:
    samples = [[i * 0.01, 0.0] for i in range(50_000)]
    body = {
        "base": {"trajectory": {"samples": samples}, "duration_s": 0.1},
        "grid": {"controller.w4": [float(i) for i in range(points)]},
    }
    content = json.dumps(body).encode()
    with httpx.Client(base_url=server.url, timeout=300) as client:
        prober = Prober(server.url)
        time.sleep(1.0)
        t0 = time.perf_counter()
        answer = client.post(
            "/v1/sweeps", content=content, headers={"Content-Type": "application/json"}
        )
        answered_s = time.perf_counter() - t0
        figures = prober.figures()
        answer.raise_for_status()
        client.delete(f"/v1/sweeps/{answer.json()['id']}")  # a baseline may lack it: 405
    return {"body_mb": len(content) / 2**20, "points": points, "answer_s": answered_s, **figures}


async def _hold_streams(url: str, path: str, count: int, seconds: float) -> int:
    opened = 0

    async def one(client: httpx.AsyncClient) -> None:
        nonlocal opened
        async with client.stream("GET", path) as response:
            response.raise_for_status()
            opened += 1
            async for _ in response.aiter_lines():
                pass

    limits = httpx.Limits(max_connections=count + 10)
    async with httpx.AsyncClient(base_url=url, timeout=60, limits=limits) as client:
        tasks = [asyncio.create_task(one(client)) for _ in range(count)]
        await asyncio.sleep(seconds)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return opened


def streams(server: ServerProcess, count: int = 300, seconds: float = 10.0) -> dict:
    with httpx.Client(base_url=server.url, timeout=60) as client:
        run_id = client.post("/v1/runs", json=LONG_RUN).json()["id"]
        prober = Prober(server.url)
        opened = asyncio.run(_hold_streams(server.url, f"/v1/runs/{run_id}/events", count, seconds))
        figures = prober.figures()
        client.delete(f"/v1/runs/{run_id}")
    return {"streams": count, "opened": opened, "seconds": seconds, **figures}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench-out" / "bounds.json")
    parser.add_argument(
        "--baseline", default="main", help="git ref measured side by side ('' for none)"
    )
    args = parser.parse_args()
    result: dict = {"load_average_1min_before": psutil.getloadavg()[0], "targets": TARGETS}
    servers: list[tuple[str, type]] = [("this", ServerProcess)]
    folder = None
    if args.baseline:
        from baseline import baseline_server_class

        baseline, commit, folder = baseline_server_class(args.baseline)
        servers.insert(0, (f"{args.baseline} ({commit})", baseline))
    env = {"DDC_MAX_STREAMS_PER_KEY": "400"}
    try:
        for name, scenario in (("idle", idle), ("sweep", sweep), ("streams", streams)):
            for label, server_class in servers:
                with tempfile.TemporaryDirectory(prefix=f"ddc-bounds-{name}-") as tmp:
                    data = Path(tmp) / "data"
                    with server_class(data, ["--workers", "2"], env=env) as server:
                        # The baseline checks a sweep in O(points x base): 200 points.
                        baseline_sweep = scenario is sweep and label != "this"
                        figures = sweep(server, 200) if baseline_sweep else scenario(server)
                key = name if label == "this" else f"{name}_baseline"
                result[key] = {"server": label, **figures}
                print(key, json.dumps(result[key]), flush=True)
    finally:
        if folder is not None:
            folder.cleanup()
    result["load_average_1min_after"] = psutil.getloadavg()[0]
    result["meets_targets"] = {
        "sweep_answered_within_2_s": result["sweep"]["answer_s"] <= TARGETS["sweep_answer_s"],
        "sweep_health_p99": result["sweep"]["health_p99_ms"] <= TARGETS["health_p99_ms"],
        "streams_health_p99": result["streams"]["health_p99_ms"] <= TARGETS["health_p99_ms"],
        "all_streams_opened": result["streams"]["opened"] == result["streams"]["streams"],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["meets_targets"]))
    return 0 if all(result["meets_targets"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
