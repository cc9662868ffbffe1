"""Kernels compiled for a generic x86-64 CPU (the Docker image's cache) against the host's.

The Docker image builds its numba cache with ``NUMBA_CPU_NAME=generic`` so that a
container on any x86-64 host loads it instead of compiling at start. This script
measures what that costs the simulations, side by side in one run: for each target it
fills a fresh cache (``ddc warmup``), then times ``ddc simulate`` runs in fresh
interpreters, alternating the two targets, and reports each one's median of the
simulation's own wall time (``--json``'s ``wall_time_s``) and their ratio.

Usage: ``python benchmarks/numba_cpu.py [--repeats 5] [--out bench-out/numba_cpu.json]``
from the repository root.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ("host", "generic")
RUNS = {
    "ideal PID+FSA": ["--plant", "ideal"],
    "hydraulic PID+FSA": ["--plant", "hydraulic"],
    "ideal MPC2": ["--plant", "ideal", "--controller", "mpc2"],
}


def _env(target: str, cache: Path) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache)}
    env.pop("NUMBA_CPU_NAME", None)
    env.pop("NUMBA_CPU_FEATURES", None)
    if target == "generic":
        env["NUMBA_CPU_NAME"] = "generic"
    return env


def _ddc(args: list[str], env: dict[str, str]) -> str:
    command = [sys.executable, "-m", "ddc_cli", *args]
    return subprocess.run(command, env=env, check=True, capture_output=True, text=True).stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "bench-out" / "numba_cpu.json")
    args = parser.parse_args()
    from ddc_core.machine import describe_machine

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as caches:
        envs = {t: _env(t, Path(caches) / t) for t in TARGETS}
        for env in envs.values():
            _ddc(["warmup"], env)
        walls: dict[str, dict[str, list[float]]] = {n: {t: [] for t in TARGETS} for n in RUNS}
        for _ in range(args.repeats):
            for name, flags in RUNS.items():
                for target in TARGETS:
                    out = _ddc(["simulate", *flags, "--json", "--no-progress"], envs[target])
                    walls[name][target].append(json.loads(out)["metrics"]["wall_time_s"])
    rows = {}
    for name, by_target in walls.items():
        medians = {t: statistics.median(v) for t, v in by_target.items()}
        rows[name] = {
            "median_wall_s": medians,
            "generic_over_host": medians["generic"] / medians["host"],
            "wall_s": by_target,
        }
    report = {
        "benchmark": "numba_cpu",
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": describe_machine(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "repeats": args.repeats,
        "runs": rows,
    }
    print(f"{'run':<20} {'host s':>8} {'generic s':>10} {'generic/host':>13}")
    for name, row in rows.items():
        m = row["median_wall_s"]
        print(f"{name:<20} {m['host']:8.3f} {m['generic']:10.3f} {row['generic_over_host']:13.2f}")
    print(f"{report['machine']}; load average before {load_before}, after {os.getloadavg()}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
