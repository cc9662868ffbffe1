"""Worker start-up: processes forked with the kernels preloaded against plain ones.

The local worker pools (``ddc serve``'s slots, the library's sweep pools) start their
processes through :func:`ddc_core.sweeps.pool_context`: a forkserver that first imports
``ddc_core.pool_preload`` (numpy, pydantic, numba and every cached kernel). This script
measures, side by side in one run, that context ("preloaded") and a plain forkserver
("plain", what the pools used before), each in fresh interpreters:

* ``first_s``: from the first ``Process.start()`` (the forkserver starts too) to the end of
  a first short run (0.1 s, ideal plant, PID+FSA) inside the worker;
* ``restart_s`` and ``restart_cpu_s``: the same for a further worker of the running
  forkserver, which is what a worker restarted after a crash or a cancel costs; the CPU
  is the worker's own;
* ``four_s`` and ``four_uss_mb``: four workers started at once until all have run, and the
  memory each holds alone (USS: pages it shares with the forkserver not counted).

Usage: ``python benchmarks/workers.py [--repeats 5] [--out bench-out/workers.json]`` from
the repository root, with the kernels cached (``ddc warmup``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("preloaded", "plain")


def _worker(conn) -> None:
    """Run one short simulation, report when it ended and this process's CPU, then wait."""
    from ddc_core import SimulationConfig, simulate

    simulate(SimulationConfig.model_validate({"duration_s": 0.1}))
    usage = resource.getrusage(resource.RUSAGE_SELF)
    conn.send((time.perf_counter(), usage.ru_utime + usage.ru_stime))
    conn.recv()  # exit when told, so that the parent can read the memory first


def _start(context, count: int) -> tuple[float, list[float], list[float]]:
    """Start ``count`` workers; seconds until all ran, their CPU seconds and USS in MB."""
    import psutil

    t0 = time.perf_counter()
    pipes, processes = [], []
    for _ in range(count):
        parent, child = context.Pipe()
        process = context.Process(target=_worker, args=(child,))
        process.start()
        pipes.append(parent)
        processes.append(process)
    reports = [pipe.recv() for pipe in pipes]
    uss = [psutil.Process(p.pid).memory_full_info().uss / 2**20 for p in processes]
    for pipe, process in zip(pipes, processes, strict=True):
        pipe.send("exit")
        process.join()
    return max(end for end, _ in reports) - t0, [cpu for _, cpu in reports], uss


def measure(variant: str, restarts: int) -> dict:
    """One fresh forkserver of ``variant``: the first worker, restarts, four at once."""
    from ddc_core.sweeps import pool_context

    if variant == "preloaded":
        context = pool_context()
    else:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["__main__"])
    first_s, _, _ = _start(context, 1)
    restarts_run = [_start(context, 1) for _ in range(restarts)]
    four_s, _, four_uss = _start(context, 4)
    return {
        "first_s": first_s,
        "restart_s": [s for s, _, _ in restarts_run],
        "restart_cpu_s": [cpu[0] for _, cpu, _ in restarts_run],
        "four_s": four_s,
        "four_uss_mb": four_uss,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="fresh interpreters per variant")
    parser.add_argument("--restarts", type=int, default=5, help="restarts per interpreter")
    parser.add_argument("--out", type=Path, default=Path("bench-out/workers.json"))
    parser.add_argument("--child", choices=VARIANTS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.child, args.restarts)))
        return
    runs: dict[str, list[dict]] = {variant: [] for variant in VARIANTS}
    for _ in range(args.repeats):  # interleaved, so that both see the same machine
        for variant in VARIANTS:
            done = subprocess.run(
                [sys.executable, __file__, "--child", variant, "--restarts", str(args.restarts)],
                cwd=ROOT,
                env={**os.environ, "PYTHONPATH": str(ROOT)},
                check=True,
                capture_output=True,
                text=True,
            )
            runs[variant].append(json.loads(done.stdout))
    summary = {
        variant: {
            "first_s": statistics.median(r["first_s"] for r in rs),
            "restart_s": statistics.median(s for r in rs for s in r["restart_s"]),
            "restart_cpu_s": statistics.median(s for r in rs for s in r["restart_cpu_s"]),
            "four_s": statistics.median(r["four_s"] for r in rs),
            "four_uss_mb": statistics.median(m for r in rs for m in r["four_uss_mb"]),
        }
        for variant, rs in runs.items()
    }
    print(f"{'medians':<12}" + "".join(f"{k:>15}" for k in summary["plain"]))
    for variant, row in summary.items():
        print(f"{variant:<12}" + "".join(f"{v:>15.3f}" for v in row.values()))
    ratios = {key: summary["plain"][key] / summary["preloaded"][key] for key in summary["plain"]}
    print(f"{'plain/pre':<12}" + "".join(f"{v:>15.1f}" for v in ratios.values()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "machine": {
                    "python": platform.python_version(),
                    "cores": os.cpu_count(),
                    "load_1min": os.getloadavg()[0],
                },
                "repeats": args.repeats,
                "restarts": args.restarts,
                "summary": summary,
                "plain_over_preloaded": ratios,
                "runs": runs,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"written: {args.out}")


if __name__ == "__main__":
    main()
