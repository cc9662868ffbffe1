"""Start-up latency of the command line; prints a table, writes JSON.

Measures, each beside ``python -c pass`` (the interpreter's own start):

* ``python -c "import ddc_core.config"`` and ``ddc --help`` (``python -m ddc_cli --help``):
  median wall time of ``--repeats`` fresh interpreters; target 0.3 s each;
* the first ``ddc simulate`` on an empty numba cache (``NUMBA_CACHE_DIR`` a new temporary
  folder): the time until its first line ("compiling solver kernels, first run only...")
  reaches stderr; target 1 s. The process is stopped there;
* with ``--serve``, the first ``ddc serve`` on an empty cache: its first line, and the time
  until ``/v1/health`` answers (every kernel compiles before the API starts).

Usage: ``python benchmarks/startup.py [--repeats 9] [--serve] [--out bench-out/startup.json]``
from the repository root.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS_S = {
    "import_config_s": 0.3,
    "ddc_help_s": 0.3,
    "first_notice_simulate_s": 1.0,
    "first_notice_serve_s": 1.0,
}
COMMANDS = {
    "python_pass_s": ["-c", "pass"],
    "import_config_s": ["-c", "import ddc_core.config"],
    "ddc_help_s": ["-m", "ddc_cli", "--help"],
}


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), **extra}


def times_s(args: list[str], repeats: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + sys) times of ``repeats`` fresh ``python ARGS`` processes."""
    walls, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, *args], cwd=ROOT, env=_env(), check=True, stdout=subprocess.DEVNULL
        )
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return walls, cpus


def _start(args: list[str], cache_dir: str) -> tuple[subprocess.Popen, float]:
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "ddc_cli", *args],
        cwd=ROOT,
        env=_env(NUMBA_CACHE_DIR=cache_dir),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, t0


def first_notice_s(args: list[str]) -> tuple[float, str]:
    """Seconds from the start of ``ddc ARGS`` on an empty numba cache to its first stderr
    output, and that output; the process is stopped then."""
    with tempfile.TemporaryDirectory(prefix="ddc-numba-") as cache:
        proc, t0 = _start(args, cache)
        first = proc.stderr.read(1)  # the notice is flushed before its line ends
        elapsed = time.perf_counter() - t0
        proc.kill()
        rest = proc.communicate()[1]
    return elapsed, (first + rest).splitlines()[0] if first else ""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cold_serve() -> dict:
    """First ``ddc serve`` on an empty cache: first stderr output, then the API's answer."""
    with (
        tempfile.TemporaryDirectory(prefix="ddc-numba-") as cache,
        tempfile.TemporaryDirectory(prefix="ddc-data-") as data,
    ):
        port = _free_port()
        proc, t0 = _start(
            [
                "serve",
                "--port",
                str(port),
                "--data-dir",
                data,
                "--dashboard-port",
                str(_free_port()),
            ],
            cache,
        )
        lines: list[str] = []
        first_at: list[float] = []

        def drain() -> None:
            first = proc.stderr.read(1)  # the notice is flushed before its line ends
            first_at.append(time.perf_counter() - t0)
            lines.extend((first + proc.stderr.read()).splitlines())

        threading.Thread(target=drain, daemon=True).start()
        answered = None
        while answered is None and proc.poll() is None and time.perf_counter() - t0 < 300:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/v1/health", timeout=1)
                answered = time.perf_counter() - t0
            except OSError:
                time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    return {
        "first_notice_s": first_at[0] if first_at else None,
        "api_answers_s": answered,
        "first_line": lines[0] if lines else "",
        "exit_code": proc.returncode,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9, help="fresh interpreters per figure")
    parser.add_argument(
        "--serve",
        action="store_true",
        help="also time a first ddc serve on an empty cache (30-60 s)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=ROOT / "bench-out" / "startup.json",
        help="JSON output; benchmarks/results/startup.json refreshes the committed numbers",
    )
    args = parser.parse_args()
    load_before = os.getloadavg()
    runs = {name: times_s(argv, args.repeats) for name, argv in COMMANDS.items()}
    measured = {name: statistics.median(walls) for name, (walls, _) in runs.items()}
    cpu = {name: statistics.median(cpus) for name, (_, cpus) in runs.items()}
    notice_s, notice = first_notice_s(["simulate", "--no-progress"])
    measured["first_notice_simulate_s"] = notice_s
    serve = cold_serve() if args.serve else None
    if serve is not None:
        measured["first_notice_serve_s"] = serve["first_notice_s"]
    verdict = {
        key: {
            "value": measured[key],
            "target": f"<= {limit:g}",
            "met": measured[key] is not None and measured[key] <= limit,
        }
        for key, limit in TARGETS_S.items()
        if key in measured
    }
    report = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cpus_visible": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_1_5_15_before": load_before,
            "load_average_1_5_15_after": os.getloadavg(),
        },
        "measured_at_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "repeats": args.repeats,
        "wall_times_s": {k: w for k, (w, _) in runs.items()},
        "cpu_times_s": {k: c for k, (_, c) in runs.items()},
        "median_s": measured,
        "median_cpu_s": cpu,
        "first_notice": notice,
        "cold_serve": serve,
        "targets": verdict,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    base = measured["python_pass_s"]
    print(
        f"load average {load_before[0]:.2f} on {os.cpu_count()} CPUs; median of {args.repeats} runs"
    )
    print(f"{'quantity':<46}{'wall s':>8}{'- pass':>8}{'target':>9}  met  CPU s")
    print(f"{'python -c pass':<46}{base:>8.3f}{'':>24}{cpu['python_pass_s']:.3f}")
    for key, label in (
        ("import_config_s", 'python -c "import ddc_core.config"'),
        ("ddc_help_s", "ddc --help"),
        ("first_notice_simulate_s", "first ddc simulate, cold: first line"),
        ("first_notice_serve_s", "first ddc serve, cold: first line"),
    ):
        if key in verdict:
            v = verdict[key]
            cpu_s = f"{cpu[key]:.3f}" if key in cpu else ""
            print(
                f"{label:<46}{v['value']:>8.3f}{v['value'] - base:>8.3f}{v['target']:>9}  "
                f"{'yes' if v['met'] else 'NO ':<5}{cpu_s}"
            )
    if serve is not None:
        print(f"{'first ddc serve, cold: API answers':<46}{serve['api_answers_s']:>8.1f}")
    print(f"first line: {notice}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
