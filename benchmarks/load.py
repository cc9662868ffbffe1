"""Load test of the job API on loopback: throughput, paced latency and a noisy neighbour.

One command gives every figure (``python3 benchmarks/load.py``), each on a fresh server
with 2 local workers and a fresh data dir:

- **closed loop**: 50 clients submit 1000 default runs back to back, each with a unique
  Idempotency-Key on a raw keep-alive connection, spread over two processes. Submit
  throughput (target >= 1000/s) and p99 beside its lower bound clients / throughput.
- **paced**: the same 1000 runs at 200 submissions/s; submit p99 (target <= 20 ms).
- **noisy neighbour**: key A floods the queue with sweeps of ~0.5 s runs while key B
  submits a 1 s run every 0.5 s; B's queue wait (dispatch - submission) p99 (<= 3 s).
- **side by side**: the closed loop again, ``--pairs`` times alternating the server of
  ``--baseline`` (default ``main``, exported by ``benchmarks/baseline.py``) and this
  tree's; the median ratio of their throughputs (target >= 0.9: hardening must not cost
  throughput).

Also: every run finished exactly once, peak RSS, the data dir's size. Writes
``--out`` (default ``bench-out/load.json``; pass ``benchmarks/results/load.json`` to
refresh the committed figures) and prints tables. ``--scenario`` runs one part alone.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import sqlite3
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

from load_report import TARGETS, print_table, verdicts  # noqa: E402

from tests.support.server_process import ServerProcess, wait_run  # noqa: E402

NEIGHBOUR_RUN = {
    "plant": {"kind": "hydraulic", "step_s": 1e-5},
    "duration_s": 10.0,
    "trajectory": {"segments": [{"duration_s": 10.0, "target_m": 0.0}]},
}


class RssSampler:
    """Peak RSS of a process and of all its descendants, sampled every 0.2 s."""

    def __init__(self, pid: int):
        self.root = psutil.Process(pid)
        self.peak_server_mb = 0.0
        self.peak_workers_mb = 0.0
        self.peak_total_mb = 0.0
        self.worker_count = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                server = self.root.memory_info().rss / 2**20
                children = self.root.children(recursive=True)
                workers = 0.0
                for child in children:
                    try:
                        workers += child.memory_info().rss / 2**20
                    except psutil.NoSuchProcess:
                        pass
            except psutil.NoSuchProcess:
                return
            self.peak_server_mb = max(self.peak_server_mb, server)
            self.peak_workers_mb = max(self.peak_workers_mb, workers)
            self.peak_total_mb = max(self.peak_total_mb, server + workers)
            self.worker_count = max(self.worker_count, len(children))
            time.sleep(0.2)

    def __enter__(self) -> RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


class RawConnection:
    """A minimal HTTP/1.1 keep-alive connection for the timed requests.

    The load generator shares the machine's two cores with the server and its workers;
    httpx spends about a millisecond of CPU per request, as much as the server itself, so
    the timed posts go through this instead (the server's answers carry Content-Length).
    """

    def __init__(self, url: str):
        parsed = httpx.URL(url)
        self.host, self.port = parsed.host, parsed.port

    async def open(self) -> None:
        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)

    async def request(
        self, method: str, path: str, body: bytes = b"", headers: dict | None = None
    ) -> tuple[int, bytes]:
        lines = [
            f"{method} {path} HTTP/1.1",
            f"Host: {self.host}:{self.port}",
            f"Content-Length: {len(body)}",
            "Content-Type: application/json",
        ]
        lines += [f"{k}: {v}" for k, v in (headers or {}).items()]
        self.writer.write(("\r\n".join(lines) + "\r\n\r\n").encode() + body)
        status = int((await self.reader.readline()).split()[1])
        length = 0
        while (line := await self.reader.readline()) not in (b"\r\n", b""):
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        return status, await self.reader.readexactly(length)

    def close(self) -> None:
        self.writer.close()


async def _clients(
    url: str,
    numbers: list[int],
    shares: list[int],
    clients: int,
    rate_per_s: float,
    barrier,
    start_at,
) -> tuple[list[str], list[float], float]:
    """This process's clients: connect, wait for the common start, post their shares."""
    latencies: list[float] = []
    ids: list[str] = []

    async def client(number: int, share: int, conn: RawConnection) -> None:
        t_start = start_at.value
        for i in range(share):
            if rate_per_s > 0:
                due = t_start + (i * clients + number) / rate_per_s
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
            t0 = time.perf_counter()
            status, body = await conn.request(
                "POST", "/v1/runs", b"{}", {"Idempotency-Key": f"load-{number}-{i}"}
            )
            latencies.append(time.perf_counter() - t0)
            if status != 202:
                raise RuntimeError(f"submit answered {status}: {body[:200]!r}")
            ids.append(json.loads(body)["id"])

    conns = [RawConnection(url) for _ in numbers]
    try:
        for conn in conns:  # open each connection before the clock starts
            await conn.open()
            status, _ = await conn.request("GET", "/v1/health")
            assert status == 200
        await asyncio.to_thread(barrier.wait)  # every process connected
        await asyncio.to_thread(barrier.wait)  # the start time is set
        await asyncio.gather(
            *(client(n, s, c) for n, s, c in zip(numbers, shares, conns, strict=True))
        )
    finally:
        for conn in conns:
            conn.close()
    return ids, latencies, time.perf_counter()


def _client_process(url, numbers, shares, clients, rate_per_s, barrier, start_at, results):
    results.put(asyncio.run(_clients(url, numbers, shares, clients, rate_per_s, barrier, start_at)))


def submit_all(
    url: str, runs: int, clients: int, rate_per_s: float, processes: int
) -> tuple[list[str], list[float], float]:
    """Every client posts its share; returns ids, latencies (s) and the wall time.

    The clients are spread over ``processes`` load-generator processes, so that the
    generator's own CPU time (httpx, JSON) does not queue the requests it times. Each
    client opens its connection first (not timed). With ``rate_per_s`` 0 the clients post
    back to back (closed loop); otherwise submission ``k`` (over all clients) is sent at
    ``k / rate_per_s`` after the start.
    """
    share = [runs // clients + (1 if c < runs % clients else 0) for c in range(clients)]
    groups = [list(range(clients))[p::processes] for p in range(processes)]
    ctx = multiprocessing.get_context("spawn")
    barrier, start_at, results = ctx.Barrier(processes + 1), ctx.Value("d", 0.0), ctx.Queue()
    procs = [
        ctx.Process(
            target=_client_process,
            daemon=True,
            args=(url, g, [share[c] for c in g], clients, rate_per_s, barrier, start_at, results),
        )
        for g in groups
        if g
    ]
    for proc in procs:
        proc.start()
    barrier.wait()
    start_at.value = time.perf_counter()
    barrier.wait()
    ids: list[str] = []
    latencies: list[float] = []
    end = start_at.value
    for _ in procs:
        got_ids, got_latencies, got_end = results.get(timeout=600)
        ids += got_ids
        latencies += got_latencies
        end = max(end, got_end)
    for proc in procs:
        proc.join(timeout=10)
    return ids, latencies, end - start_at.value


def all_runs(http: httpx.Client) -> list[dict]:
    """Every stored run, through the paginated list."""
    runs, cursor = [], None
    while True:
        page = (
            http.get("/v1/runs", params={"limit": 500, **({"cursor": cursor} if cursor else {})})
            .raise_for_status()
            .json()
        )
        runs += page["data"]
        cursor = page["next_cursor"]
        if cursor is None:
            return runs


def wait_all_finished(http: httpx.Client, expected: int, timeout_s: float) -> float:
    """Seconds until ``expected`` runs are final (polling /v1/health)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        health = http.get("/v1/health").json()
        if health["queued"] == 0 and health["running"] == 0:
            return time.perf_counter() - t0
        time.sleep(0.2)
    raise TimeoutError(f"runs still unfinished after {timeout_s} s")


def folder_size_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def one_run_bytes(db_path: Path, run_id: str) -> dict:
    """Stored bytes of one run: its row (config, metrics) and its npz time series."""
    with sqlite3.connect(db_path) as conn:
        row = conn.execute(
            "SELECT length(config_json) + length(metrics_json) FROM runs WHERE id = ?", (run_id,)
        ).fetchone()[0]
        npz = conn.execute(
            "SELECT length(npz) FROM timeseries WHERE run_id = ?", (run_id,)
        ).fetchone()[0]
    return {"row_bytes": row, "timeseries_npz_bytes": npz, "total_bytes": row + npz}


def measure_submits(
    runs: int,
    clients: int,
    workers: int,
    rate_per_s: float,
    processes: int,
    timeout_s: float,
    server_class: type = ServerProcess,
) -> dict:
    """Submit ``runs`` default runs from ``clients`` (closed loop, or paced); the figures.
    ``server_class`` is the ``ServerProcess`` of the tree to serve (another commit's)."""
    with tempfile.TemporaryDirectory(prefix="ddc-load-") as tmp:
        data = Path(tmp) / "data"
        server = server_class(data, ["--workers", str(workers)]).start()
        try:
            with (
                httpx.Client(base_url=server.url, timeout=60) as http,
                RssSampler(server.pid) as rss,
            ):
                # Warm both workers (process start, kernel load) before measuring.
                warm = [http.post("/v1/runs", json={}).json()["id"] for _ in range(workers)]
                for run_id in warm:
                    wait_run(http, run_id, timeout_s=120)
                one_run = one_run_bytes(server.data_dir / "ddc.sqlite3", warm[0])
                ids, latencies, submit_s = submit_all(
                    server.url, runs, clients, rate_per_s, processes
                )
                finish_s = wait_all_finished(http, runs, timeout_s)
                stored = [r for r in all_runs(http) if r["id"] not in warm]
        finally:
            server.stop()
        size_after = folder_size_bytes(data)
    lat_ms = np.array(latencies) * 1e3
    statuses: dict[str, int] = {}
    for run in stored:
        statuses[run["status"]] = statuses.get(run["status"], 0) + 1
    stored_ids = [r["id"] for r in stored]
    throughput = len(ids) / submit_s
    return {
        "runs": runs,
        "clients": clients,
        "workers": workers,
        "mode": f"paced at {rate_per_s:g}/s" if rate_per_s > 0 else "closed loop",
        "submitted": len(ids),
        "lost": len(set(ids) - set(stored_ids)),
        "duplicated": len(stored_ids) - len(set(stored_ids)),
        "statuses": statuses,
        "submit_p50_ms": float(np.percentile(lat_ms, 50)),
        "submit_p99_ms": float(np.percentile(lat_ms, 99)),
        "submit_throughput_per_s": throughput,
        "latency_bound_ms": clients / throughput * 1e3,
        "completion_throughput_per_s": runs / (submit_s + finish_s),
        "rss_server_and_workers_mb": rss.peak_total_mb,
        "data_dir_mb": size_after / 2**20,
        "one_default_run": one_run,
    }


def measure_noisy_neighbour(
    workers: int, sweeps: int = 4, points: int = 30, short_runs: int = 30
) -> dict:
    """Key A floods with sweeps; key B submits a short run every 0.5 s; B's queue waits."""
    with tempfile.TemporaryDirectory(prefix="ddc-neighbour-") as tmp:
        keys = Path(tmp) / "keys.txt"
        keys.write_text("key-a-flood\nkey-b-short\n")
        server = ServerProcess(
            Path(tmp) / "data", ["--workers", str(workers)], env={"DDC_API_KEYS": str(keys)}
        ).start()
        try:
            a = httpx.Client(
                base_url=server.url, timeout=60, headers={"Authorization": "Bearer key-a-flood"}
            )
            b = httpx.Client(
                base_url=server.url, timeout=60, headers={"Authorization": "Bearer key-b-short"}
            )
            for run_id in [
                b.post("/v1/runs", json=NEIGHBOUR_RUN).json()["id"] for _ in range(workers)
            ]:
                wait_run(b, run_id, timeout_s=120)  # warm the workers
            grid = {"controller.w4": [float(i) for i in range(points)]}
            for _ in range(sweeps):
                response = a.post("/v1/sweeps", json={"base": NEIGHBOUR_RUN, "grid": grid})
                response.raise_for_status()
            queued_a = a.get("/v1/runs", params={"status": "queued", "limit": 1}).json()
            mine = []
            for _ in range(short_runs):
                mine.append(b.post("/v1/runs", json={"duration_s": 1.0}).json()["id"])
                time.sleep(0.5)
            done = [wait_run(b, run_id, timeout_s=300) for run_id in mine]
            a_runs = a.get("/v1/runs", params={"status": "succeeded", "limit": 500}).json()
            a.close()
            b.close()
        finally:
            server.stop()
    waits = np.array([_epoch(r["started_at"]) - _epoch(r["created_at"]) for r in done])
    a_wall = [_epoch(r["finished_at"]) - _epoch(r["started_at"]) for r in a_runs["data"]]
    return {
        "workers": workers,
        "a_sweeps": sweeps,
        "a_points_each": points,
        "a_queued_when_b_started": queued_a["count"],
        "b_runs": short_runs,
        "b_succeeded": sum(r["status"] == "succeeded" for r in done),
        "b_wait_p50_s": float(np.percentile(waits, 50)),
        "b_wait_p99_s": float(np.percentile(waits, 99)),
        "b_wait_max_s": float(waits.max()),
        "a_run_wall_median_s": float(np.median(a_wall)) if a_wall else None,
    }


def side_by_side(args: argparse.Namespace) -> dict:
    """Closed-loop throughput of ``args.baseline`` and of this tree, alternated in pairs
    (baseline first, then this tree) so that both see the same machine; the median ratio."""
    from baseline import baseline_server_class

    baseline, commit, folder = baseline_server_class(args.baseline)
    pairs = []
    try:
        for _ in range(args.pairs):
            figures = [
                measure_submits(
                    args.runs,
                    args.clients,
                    args.workers,
                    0.0,
                    args.client_processes,
                    args.timeout_s,
                    server_class,
                )["submit_throughput_per_s"]
                for server_class in (baseline, ServerProcess)
            ]
            pairs.append({"baseline_per_s": figures[0], "this_per_s": figures[1]})
    finally:
        folder.cleanup()
    ratios = [p["this_per_s"] / p["baseline_per_s"] for p in pairs]
    return {
        "baseline": f"{args.baseline} ({commit})",
        "pairs": pairs,
        "ratio_median": float(np.median(ratios)),
        "load_average_1min": psutil.getloadavg()[0],
    }


def _epoch(stamp: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(stamp).timestamp()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", choices=["all", "closed", "paced", "neighbour"], default="all"
    )
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--rate-per-s",
        type=float,
        default=200.0,
        help="submissions per second of the paced scenario",
    )
    parser.add_argument("--client-processes", type=int, default=2)
    parser.add_argument("--timeout-s", type=float, default=600.0)
    parser.add_argument("--out", type=Path, default=ROOT / "bench-out" / "load.json")
    parser.add_argument(
        "--baseline",
        default="main",
        help="git ref whose server runs the closed loop side by side ('' for none)",
    )
    parser.add_argument("--pairs", type=int, default=2, help="baseline/this pairs, alternated")
    args = parser.parse_args(argv)
    if not (1 <= args.runs <= 5000 and 1 <= args.clients <= 200):
        parser.error("--runs must be 1..5000 and --clients 1..200 (bounded load)")
    result: dict = {
        "cpu_count": psutil.cpu_count(),
        "load_average_1min_before": psutil.getloadavg()[0],
        "targets": TARGETS,
    }
    if args.scenario in ("all", "closed"):
        result["closed"] = measure_submits(
            args.runs, args.clients, args.workers, 0.0, args.client_processes, args.timeout_s
        )
        if args.baseline:
            result["closed_side_by_side"] = side_by_side(args)
    if args.scenario in ("all", "paced"):
        result["paced"] = measure_submits(
            args.runs,
            args.clients,
            args.workers,
            args.rate_per_s,
            args.client_processes,
            args.timeout_s,
        )
    if args.scenario in ("all", "neighbour"):
        result["neighbour"] = measure_noisy_neighbour(args.workers)
    result["load_average_1min_after"] = psutil.getloadavg()[0]
    result["meets_targets"] = verdicts(result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print_table(result)
    return 0 if all(result["meets_targets"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
