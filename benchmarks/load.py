"""Load test of the job API on loopback: 50 concurrent clients submit 1000 default runs.

Starts ``python -m server`` (2 local workers) on a fresh data dir, warms both workers,
then each client submits its share back to back with a unique Idempotency-Key, on a raw
keep-alive connection, the clients spread over ``--client-processes`` processes. Reports
submit latency p50/p99, submit and completion throughput, whether every run finished
exactly once, peak RSS of the server and of its worker processes, the data dir's size
and the stored size of one default 38 s run. Writes ``benchmarks/results/load.json``
and prints a table. Bounded: ``--timeout-s`` (default 600 s) for the whole test.

Usage: ``python3 benchmarks/load.py [--runs 1000] [--clients 50] [--workers 2]
[--rate-per-s R] [--out load.json]``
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

from tests.support.server_process import ServerProcess, wait_run  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
TARGETS = {"lost": 0, "duplicated": 0, "submit_p99_ms": 50.0, "rss_server_and_workers_mb": 800.0,
           "data_dir_mb": 200.0}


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

    async def request(self, method: str, path: str, body: bytes = b"",
                      headers: dict | None = None) -> tuple[int, bytes]:
        lines = [f"{method} {path} HTTP/1.1", f"Host: {self.host}:{self.port}",
                 f"Content-Length: {len(body)}", "Content-Type: application/json"]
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


async def _clients(url: str, numbers: list[int], shares: list[int], clients: int,
                   rate_per_s: float, barrier, start_at) -> tuple[list[str], list[float], float]:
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
            status, body = await conn.request("POST", "/v1/runs", b"{}",
                                              {"Idempotency-Key": f"load-{number}-{i}"})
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
        await asyncio.to_thread(barrier.wait)   # every process connected
        await asyncio.to_thread(barrier.wait)   # the start time is set
        await asyncio.gather(*(client(n, s, c) for n, s, c in zip(numbers, shares, conns, strict=False)))
    finally:
        for conn in conns:
            conn.close()
    return ids, latencies, time.perf_counter()


def _client_process(url, numbers, shares, clients, rate_per_s, barrier, start_at, results):
    results.put(asyncio.run(_clients(url, numbers, shares, clients, rate_per_s, barrier,
                                     start_at)))


def submit_all(url: str, runs: int, clients: int, rate_per_s: float,
               processes: int) -> tuple[list[str], list[float], float]:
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
    procs = [ctx.Process(target=_client_process, daemon=True,
                         args=(url, g, [share[c] for c in g], clients, rate_per_s, barrier,
                               start_at, results)) for g in groups if g]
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
        page = http.get("/v1/runs", params={"limit": 500, **({"cursor": cursor} if cursor
                                                             else {})}).raise_for_status().json()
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
        row = conn.execute("SELECT length(config_json) + length(metrics_json) FROM runs "
                           "WHERE id = ?", (run_id,)).fetchone()[0]
        npz = conn.execute("SELECT length(npz) FROM timeseries WHERE run_id = ?",
                           (run_id,)).fetchone()[0]
    return {"row_bytes": row, "timeseries_npz_bytes": npz, "total_bytes": row + npz}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout-s", type=float, default=600.0)
    parser.add_argument("--rate-per-s", type=float, default=0.0,
                        help="paced submissions per second over all clients; 0: closed loop")
    parser.add_argument("--client-processes", type=int, default=2,
                        help="load-generator processes the clients are spread over")
    parser.add_argument("--out", default="load.json", help="file name under benchmarks/results")
    parser.add_argument("--worker-niceness", type=int, default=10,
                        help="DDC_WORKER_NICENESS of the server (default 10, the server's)")
    args = parser.parse_args(argv)
    if not (1 <= args.runs <= 5000 and 1 <= args.clients <= 200):
        parser.error("--runs must be 1..5000 and --clients 1..200 (bounded load)")
    with tempfile.TemporaryDirectory(prefix="ddc-load-") as tmp:
        data = Path(tmp) / "data"
        server = ServerProcess(data, ["--workers", str(args.workers)], env={
            "DDC_WORKER_NICENESS": str(args.worker_niceness)}).start()
        try:
            with httpx.Client(base_url=server.url, timeout=60) as http, \
                    RssSampler(server.pid) as rss:
                # Warm both workers (process start, numba compile) before measuring.
                warm = [http.post("/v1/runs", json={}).json()["id"] for _ in range(args.workers)]
                for run_id in warm:
                    wait_run(http, run_id, timeout_s=120)
                size_before = folder_size_bytes(data)
                one_run = one_run_bytes(server.data_dir / "ddc.sqlite3", warm[0])
                ids, latencies, submit_s = submit_all(server.url, args.runs, args.clients,
                                                      args.rate_per_s, args.client_processes)
                finish_s = wait_all_finished(http, args.runs, args.timeout_s)
                stored = [r for r in all_runs(http) if r["id"] not in warm]
            wal_size = folder_size_bytes(data)
        finally:
            server.stop()
        size_after = folder_size_bytes(data)
    lat_ms = np.array(latencies) * 1e3
    statuses = {}
    for run in stored:
        statuses[run["status"]] = statuses.get(run["status"], 0) + 1
    stored_ids = [r["id"] for r in stored]
    result = {
        "runs": args.runs, "clients": args.clients, "workers": args.workers,
        "worker_niceness": args.worker_niceness,
        "mode": (f"paced at {args.rate_per_s:g}/s" if args.rate_per_s > 0
                 else "closed loop (each client posts as soon as its last answer came)"),
        "run_config": "default (PID+FSA, ideal plant, 38 s GUIDE trajectory)",
        "submitted": len(ids), "distinct_ids": len(set(ids)),
        "stored": len(stored_ids), "lost": len(set(ids) - set(stored_ids)),
        "duplicated": len(stored_ids) - len(set(stored_ids)),
        "statuses": statuses,
        "submit_p50_ms": float(np.percentile(lat_ms, 50)),
        "submit_p99_ms": float(np.percentile(lat_ms, 99)),
        "submit_max_ms": float(lat_ms.max()),
        "submit_throughput_per_s": len(ids) / submit_s,
        "completion_throughput_per_s": args.runs / (submit_s + finish_s),
        "all_finished_after_s": submit_s + finish_s,
        "rss_server_peak_mb": rss.peak_server_mb,
        "rss_workers_peak_mb": rss.peak_workers_mb,
        "rss_server_and_workers_mb": rss.peak_total_mb,
        "child_processes": rss.worker_count,
        "data_dir_mb": size_after / 2**20,
        "data_dir_with_wal_mb": wal_size / 2**20,
        "data_dir_growth_per_run_kb": (size_after - size_before) / args.runs / 1024,
        "one_default_run": one_run,
        "cpu_count": psutil.cpu_count(), "load_average_1min": psutil.getloadavg()[0],
        "targets": TARGETS,
    }
    result["meets_targets"] = {
        "lost": result["lost"] == 0 and result["statuses"].get("succeeded") == args.runs,
        "duplicated": result["duplicated"] == 0,
        "submit_p99_ms": result["submit_p99_ms"] <= TARGETS["submit_p99_ms"],
        "rss_server_and_workers_mb": (result["rss_server_and_workers_mb"]
                                      <= TARGETS["rss_server_and_workers_mb"]),
        "data_dir_mb": result["data_dir_mb"] <= TARGETS["data_dir_mb"],
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / args.out).write_text(json.dumps(result, indent=2) + "\n")
    print_table(result)
    return 0 if all(result["meets_targets"].values()) else 1


def print_table(r: dict) -> None:
    rows = [
        ("runs submitted / distinct ids", f"{r['submitted']} / {r['distinct_ids']}", ""),
        ("lost / duplicated", f"{r['lost']} / {r['duplicated']}", "0 / 0"),
        ("final statuses", json.dumps(r["statuses"]), f"{r['runs']} succeeded"),
        ("submit latency p50", f"{r['submit_p50_ms']:.1f} ms", ""),
        ("submit latency p99", f"{r['submit_p99_ms']:.1f} ms", "<= 50 ms"),
        ("submit throughput", f"{r['submit_throughput_per_s']:.0f} /s", ""),
        ("completion throughput", f"{r['completion_throughput_per_s']:.1f} runs/s", ""),
        ("peak RSS server", f"{r['rss_server_peak_mb']:.0f} MB", ""),
        ("peak RSS workers (all children)", f"{r['rss_workers_peak_mb']:.0f} MB", ""),
        ("peak RSS server + workers", f"{r['rss_server_and_workers_mb']:.0f} MB", "<= 800 MB"),
        ("data dir after the load", f"{r['data_dir_mb']:.1f} MB", "<= 200 MB"),
        ("one default 38 s run stored", f"{r['one_default_run']['total_bytes'] / 1024:.1f} kB",
         ""),
    ]
    print(f"| load: {r['clients']} clients, {r['runs']} runs, {r['workers']} workers, "
          f"{r['mode']} | value "
          f"| target |\n|---|---|---|")
    for name, value, target in rows:
        print(f"| {name} | {value} | {target} |")


if __name__ == "__main__":
    sys.exit(main())
