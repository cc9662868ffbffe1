"""Study throughput against workers, the per-run cost by plant and controller, a projection.

Side by side in one run, each measured ``--repeats`` times in turn (medians reported):

* ``runs/s`` of one small study (``--draws`` draws x the three default controllers on
  the hydraulic plant, the committed study's truth ranges and sensor, the default 38 s
  trajectory) on the local pool with 1 and 2 workers and on a Dask ``LocalCluster``
  (real scheduler, worker processes) with 1 and 2 workers. Each executor is started and
  warmed (one run per worker) before the clock starts; the study's store is fresh.
* the wall time of one run per plant (ideal, hydraulic), controller and sensor (ideal:
  the fused PID+FSA kernel; the study's sensor: the measured path), in this process;
* a projection for 10,000 draws x 3 controllers of the committed study (38 s runs) on a
  64-core Dask cluster: the CPU seconds of one draw (the per-run medians of the study's
  case per simulated second, summed, x 38 s) x 10,000 / (64 x the 2-worker Dask
  efficiency measured here).

Usage: ``python benchmarks/study.py [--draws 4] [--repeats 3] [--out
benchmarks/results/study.json]`` from the repository root (kernels cached: ``ddc
warmup``). Writes the JSON and a Markdown table beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ddc_core.simulation import simulate  # noqa: E402
from ddc_core.study import StudySpec, load_spec, run_study  # noqa: E402
from ddc_core.study.cli import study_executor  # noqa: E402

EXECUTORS = (("local", 1), ("local", 2), ("dask", 1), ("dask", 2))
PROJECTED_DRAWS, PROJECTED_CORES = 10_000, 64
STUDY_SIMULATED_S = 38.0  # the committed study's trajectory


@contextmanager
def _executor(kind: str, workers: int):
    if kind == "local":
        with study_executor("local", workers) as pool:
            yield pool
        return
    import distributed

    with distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        address = "dask://" + cluster.scheduler_address.removeprefix("tcp://")
        with study_executor(address, None) as executor:
            yield executor


def _warm(executor, workers: int) -> None:
    from ddc_core.config import SimulationConfig
    from ddc_core.study.runner import run_study_point

    config = SimulationConfig.model_validate({"duration_s": 0.2}).model_dump_json()
    for future in [executor.submit(run_study_point, config, 3e-3) for _ in range(workers)]:
        future.result()


def throughput(spec: StudySpec, repeats: int) -> dict[str, dict]:
    """Median runs/s of ``spec`` on each executor, runs interleaved over ``repeats``."""
    rates: dict[str, list[float]] = {f"{k} x{w}": [] for k, w in EXECUTORS}
    for _ in range(repeats):
        for kind, workers in EXECUTORS:
            with _executor(kind, workers) as executor, tempfile.TemporaryDirectory() as out:
                _warm(executor, workers)
                start = time.perf_counter()
                done = run_study(spec, Path(out), executor)
                wall = time.perf_counter() - start
            assert done.complete
            rates[f"{kind} x{workers}"].append(done.ran / wall)
    return {
        name: {"runs_per_s": statistics.median(values), "all": values}
        for name, values in rates.items()
    }


def per_run_cost(spec: StudySpec, repeats: int) -> list[dict]:
    """Median wall time of one run per plant, controller and sensor, in this process."""
    rows = []
    for plant in ("ideal", "hydraulic"):
        for sensor in ("ideal", "study"):
            for label in spec.controllers:
                config = spec.config(0, label)
                update = {"plant": config.plant.model_copy(update={"kind": plant, "step_s": None})}
                if sensor == "ideal":
                    update |= {"sensor": type(config.sensor)(), "truth": None}
                config = config.model_validate({**config.model_dump(), **update})
                simulate(config)  # load this case's kernels and caches first
                walls = [simulate(config).metrics.wall_time_s for _ in range(repeats)]
                rows.append(
                    {
                        "plant": plant,
                        "sensor": sensor,
                        "controller": label,
                        "run_s": statistics.median(walls),
                        "simulated_s": config.duration_s or STUDY_SIMULATED_S,
                    }
                )
    return rows


def projection(spec: StudySpec, rates: dict, costs: list[dict]) -> dict:
    """10,000 draws on 64 cores from the figures measured here (see the module doc)."""
    per_simulated_s = sum(
        r["run_s"] / r["simulated_s"]
        for r in costs
        if r["plant"] == spec.base.plant.kind and r["sensor"] == "study"
    )
    draw_cpu_s = per_simulated_s * STUDY_SIMULATED_S
    efficiency = rates["dask x2"]["runs_per_s"] / (2 * rates["dask x1"]["runs_per_s"])
    wall_s = PROJECTED_DRAWS * draw_cpu_s / (PROJECTED_CORES * min(efficiency, 1.0))
    return {
        "draws": PROJECTED_DRAWS,
        "cores": PROJECTED_CORES,
        "draw_cpu_s": draw_cpu_s,
        "dask_2_worker_efficiency": efficiency,
        "wall_s": wall_s,
    }


def _markdown(result: dict) -> str:
    lines = [
        f"# Study throughput ({result['draws']} draws x 3 controllers, hydraulic plant, "
        f"{result['simulated_s']:g} s runs)",
        "",
        f"Command: `{result['command']}`; load average before/after "
        f"{result['load_before']} / {result['load_after']}; {result['machine']}.",
        "",
        "| executor | runs/s (median) | all repeats |",
        "|---|---|---|",
    ]
    for name, row in result["throughput"].items():
        values = ", ".join(f"{v:.3f}" for v in row["all"])
        lines.append(f"| {name} | {row['runs_per_s']:.3f} | {values} |")
    lines += ["", "| plant | sensor | controller | one run (s, median) |", "|---|---|---|---|"]
    for r in result["per_run"]:
        lines.append(f"| {r['plant']} | {r['sensor']} | {r['controller']} | {r['run_s']:.3f} |")
    p = result["projection"]
    lines += [
        "",
        f"Projection: {p['draws']} draws of 38 s on {p['cores']} cores: {p['draw_cpu_s']:.2f} "
        f"CPU s per draw, 2-worker Dask efficiency {p['dask_2_worker_efficiency']:.2f}: about "
        f"{p['wall_s'] / 60:.0f} min.",
    ]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None, help="run length (s)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/study.json")
    args = parser.parse_args()
    spec = load_spec(ROOT / "docs/study/study.toml")
    base = spec.base.model_copy(update={"duration_s": args.duration})
    spec = spec.model_copy(update={"draws": args.draws, "base": base})
    load_before = os.getloadavg()
    rates = throughput(spec, args.repeats)
    costs = per_run_cost(spec, args.repeats)
    result = {
        "command": "python benchmarks/study.py " + " ".join(sys.argv[1:]),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}",
        "draws": args.draws,
        "simulated_s": args.duration or STUDY_SIMULATED_S,
        "load_before": [round(v, 2) for v in load_before],
        "load_after": [round(v, 2) for v in os.getloadavg()],
        "throughput": rates,
        "per_run": costs,
        "projection": projection(spec, rates, costs),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    table = _markdown(result)
    args.out.with_suffix(".md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
