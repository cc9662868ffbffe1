"""Simulator speed, first-run latency, memory and stored size; prints a table, writes JSON.

Measures, on one core:

* real-time factor (simulated s per wall s, median of ``--repeats`` runs after a warm-up)
  of PID+FSA on the default 38 s trajectory, ideal and hydraulic plant;
* wall time of a first ``ddc simulate`` in a fresh environment: a subprocess with an empty
  ``NUMBA_CACHE_DIR``, so imports and JIT compilation count; then the warm second run;
* peak RSS of a 600 s hydraulic run in a subprocess, and the size of its stored result
  (``to_npz_bytes()`` plus the summary JSON).

Usage: ``python benchmarks/simulate.py [--repeats 5] [--out bench-out/simulate.json]`` from
the repository root; ``--out benchmarks/results/simulate.json`` refreshes the committed numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_OUT = ROOT / "bench-out" / "simulate.json"
TARGETS = {
    "rtf_hydraulic": (">=", 200.0),
    "rtf_ideal": (">=", 2000.0),
    "first_run_s": ("<=", 5.0),
    "peak_rss_600s_mb": ("<=", 400.0),
    "stored_600s_mb": ("<=", 2.0),
}

# Run in a subprocess: a 600 s hydraulic run, then its peak RSS and stored size as JSON.
LONG_RUN = """
import json, resource, sys
from ddc_core import PlantConfig, SimulationConfig, TrajectorySegment, simulate
rss_kb = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
segments = [TrajectorySegment(duration_s=d, target_m=x)
            for _ in range(20) for d, x in ((5, 0.1), (10, 0.1), (5, -0.08), (10, -0.08))]
config = SimulationConfig(plant=PlantConfig(kind="hydraulic"),
                          trajectory={"segments": segments})
simulate(SimulationConfig(plant=PlantConfig(kind="hydraulic"), duration_s=1.0))
before_kb = rss_kb()
result = simulate(config)
npz = len(result.to_npz_bytes())
summary = len(json.dumps(result.summary()))
print(json.dumps({"status": result.status, "simulated_s": result.metrics.simulated_s,
                  "wall_s": result.metrics.wall_time_s, "rss_before_run_kb": before_kb,
                  "peak_rss_kb": rss_kb(), "npz_bytes": npz, "summary_bytes": summary,
                  "rows": len(result.timeseries["t_s"])}))
"""


def real_time_factor(kind: str, repeats: int) -> dict:
    """Median real-time factor of PID+FSA on the default trajectory."""
    from ddc_core import PlantConfig, SimulationConfig, simulate

    config = SimulationConfig(plant=PlantConfig(kind=kind))
    simulate(config)  # warm-up: JIT compile or load the cache
    factors, cpu_factors = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        result = simulate(config)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        factors.append(result.metrics.simulated_s / wall)
        cpu_factors.append(result.metrics.simulated_s / cpu)
    return {
        "median": statistics.median(factors),
        "min": min(factors),
        "max": max(factors),
        "cpu_median": statistics.median(cpu_factors),
        "repeats": repeats,
        "step_s": config.plant.resolved_step_s,
        "simulated_s": result.metrics.simulated_s,
    }


def cli_times_s(args: list[str], cache_dir: str) -> tuple[float, float]:
    """Wall and CPU (user + sys) time of ``python -m ddc_cli`` with ``args``."""
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": cache_dir,
        "PYTHONPATH": str(ROOT),
        "PYTHONDONTWRITEBYTECODE": "1",
    }
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "ddc_cli", *args], cwd=ROOT, env=env, check=True, capture_output=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def first_run(plant: str) -> dict:
    """First (cold cache) and second (warm cache) ``ddc simulate`` wall and CPU times."""
    with tempfile.TemporaryDirectory(prefix="ddc-numba-") as cache:
        args = ["simulate", "--plant", plant, "--json"]
        cold, cold_cpu = cli_times_s(args, cache)
        warm, warm_cpu = cli_times_s(args, cache)
    return {"cold_s": cold, "warm_s": warm, "cold_cpu_s": cold_cpu, "warm_cpu_s": warm_cpu}


def long_run() -> dict:
    """Peak memory and stored size of a 600 s hydraulic run, in a fresh subprocess."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", LONG_RUN],
        cwd=ROOT,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output")
    args = parser.parse_args()
    import numba
    import numpy

    rtf = {kind: real_time_factor(kind, args.repeats) for kind in ("ideal", "hydraulic")}
    first = {plant: first_run(plant) for plant in ("ideal", "hydraulic")}
    long = long_run()
    measured = {
        "rtf_hydraulic": rtf["hydraulic"]["median"],
        "rtf_ideal": rtf["ideal"]["median"],
        "first_run_s": first["ideal"]["cold_s"],
        "peak_rss_600s_mb": long["peak_rss_kb"] / 1024,
        "stored_600s_mb": (long["npz_bytes"] + long["summary_bytes"]) / 1e6,
    }
    verdict = {}
    for key, (op, target) in TARGETS.items():
        value = measured[key]
        verdict[key] = {
            "value": value,
            "target": f"{op} {target:g}",
            "met": value >= target if op == ">=" else value <= target,
        }
    load = os.getloadavg()
    report = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cpus_visible": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": numpy.__version__,
            "numba": numba.__version__,
            "load_average_1_5_15": load,
        },
        "measured_at_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "real_time_factor": rtf,
        "first_run": first,
        "long_run_600s": long,
        "targets": verdict,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"load average {load[0]:.2f} on {os.cpu_count()} CPUs; wall-clock figures below, "
        f"CPU-time figures (less sensitive to other load) after them"
    )
    print(f"{'quantity':<44}{'measured':>12}{'target':>12}  met")
    rows = [
        ("real-time factor, hydraulic (PID+FSA)", "rtf_hydraulic", "x"),
        ("real-time factor, ideal (PID+FSA)", "rtf_ideal", "x"),
        ("first ddc simulate, cold cache [s]", "first_run_s", ""),
        ("peak RSS, 600 s hydraulic run [MB]", "peak_rss_600s_mb", ""),
        ("stored result, 600 s run [MB]", "stored_600s_mb", ""),
    ]
    for label, key, unit in rows:
        v = verdict[key]
        print(
            f"{label:<44}{v['value']:>11.1f}{unit or ' '}{v['target']:>12}  "
            f"{'yes' if v['met'] else 'NO'}"
        )
    for plant in ("ideal", "hydraulic"):
        f = first[plant]
        print(
            f"{f'ddc simulate {plant}, cold / warm cache [s]':<44}"
            f"{f['cold_s']:>6.2f} / {f['warm_s']:.2f}  (CPU {f['cold_cpu_s']:.2f} / "
            f"{f['warm_cpu_s']:.2f})"
        )
    for kind in ("ideal", "hydraulic"):
        print(f"{f'real-time factor {kind}, CPU time':<44}{rtf[kind]['cpu_median']:>11.1f}x")
    print(f"{'RSS before the 600 s run [MB]':<44}{long['rss_before_run_kb'] / 1024:>11.1f}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
