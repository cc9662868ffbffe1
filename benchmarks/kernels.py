"""The numba kernels against a baseline commit, side by side in one run.

A change to a hot kernel (the exact solver, the plants' ``advance_*`` loops) must keep its
speed. This script copies ``ddc_core`` as it is at ``--baseline`` (``git archive``) into a
temporary folder and times both trees in fresh interpreters, alternating baseline and
current ``--rounds`` times so that a change in the machine's load hits both alike. Times
are the thread's CPU time (``time.thread_time``: the kernels run on one thread), so that
waiting for a core on a busy machine does not count:

* ``solve ...``: the median over seeded cold problems (:mod:`ddc_core.mpc.cold`) of the
  best of five exact solves, in microseconds;
* ``pid+fsa ...``: the best of five fused PID+FSA runs (the plant kernels' record loop
  at 1 ms samples), in milliseconds.

It prints, per case, the median of the rounds for each tree and their ratio (current /
baseline: below 1 is faster), and the same for the best round (on a busy machine the
rounds spread widely, and the best is the one least disturbed), and writes them to
``--out``. Each tree compiles its
kernels into its own numba cache before the first round.

Usage, from the repository root::

    python3 benchmarks/kernels.py --baseline main [--rounds 7] [--out bench-out/kernels.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOLVE_CASES = {
    "solve mpc1 W1=1e-5 N=5": ({"kind": "mpc1", "w1": 1e-5}, 5),
    "solve mpc2 delta=1mm N=5": ({"kind": "mpc2", "delta_m": 1e-3}, 5),
    "solve mpc1 W1=1e-5 N=10": ({"kind": "mpc1", "w1": 1e-5}, 10),
    "solve mpc2 delta=3mm N=10": ({"kind": "mpc2", "delta_m": 3e-3}, 10),
}
PLANT_CASES = {
    "pid+fsa ideal 60 s": ("ideal", 60.0),
    "pid+fsa lag 60 s": ("lag", 60.0),
    "pid+fsa hydraulic 10 s": ("hydraulic", 10.0),
}
_PROBLEMS = 40


def measure() -> dict[str, float]:
    """Time every case with the ``ddc_core`` this interpreter imports."""
    from ddc_core.config import Mpc1Config, Mpc2Config, SimulationConfig, SystemConfig
    from ddc_core.mpc import MpcModel
    from ddc_core.mpc.cold import cold_problems
    from ddc_core.simulation import simulate
    from ddc_core.units import MS_PER_S

    found = {}
    for name, (fields, n) in SOLVE_CASES.items():
        config = (Mpc1Config if fields["kind"] == "mpc1" else Mpc2Config).model_validate(fields)
        model = MpcModel(
            SystemConfig(), config.model_copy(update={"horizon_s": round(0.1 * n, 10)})
        )
        problems = cold_problems(model, _PROBLEMS, seed=3)
        problems[0].solve_exact()  # load the kernel
        best = []
        for problem in problems:
            times = []
            for _ in range(5):
                t0 = time.thread_time()
                problem.solve_exact()
                times.append(time.thread_time() - t0)
            best.append(min(times))
        found[name] = statistics.median(best) * 1e6
    for name, (plant, duration_s) in PLANT_CASES.items():
        config = SimulationConfig.model_validate(
            {"plant": {"kind": plant}, "duration_s": duration_s}
        )
        simulate(config.model_copy(update={"duration_s": 0.1}))  # load the kernels
        times = []
        for _ in range(5):
            t0 = time.thread_time()
            simulate(config)
            times.append(time.thread_time() - t0)
        found[name] = min(times) * MS_PER_S
    return found


def _run_in(tree: Path) -> dict[str, float]:
    """:func:`measure` in a fresh interpreter that imports ``ddc_core`` from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, __file__, "--measure"],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.splitlines()[-1])


def compare(baseline: str, rounds: int) -> dict:
    """Alternate the baseline's tree and this one ``rounds`` times; medians and ratios."""
    with tempfile.TemporaryDirectory(prefix="ddc-baseline-") as folder:
        archive = subprocess.run(
            ["git", "archive", baseline, "ddc_core"], cwd=ROOT, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
        trees = {"baseline": Path(folder), "current": ROOT}
        for tree in trees.values():  # compile each tree's kernels into its own cache
            _run_in(tree)
        samples: dict[str, dict[str, list[float]]] = {name: {} for name in trees}
        for _ in range(rounds):
            for name, tree in trees.items():
                for case, value in _run_in(tree).items():
                    samples[name].setdefault(case, []).append(value)
    cases = {}
    for case, values in samples["current"].items():
        base = statistics.median(samples["baseline"][case])
        now = statistics.median(values)
        base_best, now_best = min(samples["baseline"][case]), min(values)
        cases[case] = {
            "baseline": base,
            "current": now,
            "ratio": now / base,
            "baseline_best": base_best,
            "current_best": now_best,
            "best_ratio": now_best / base_best,
        }
    return {"baseline": baseline, "rounds": rounds, "cases": cases, "samples": samples}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--baseline", default="main", help="git revision to compare against")
    parser.add_argument("--rounds", type=int, default=7, help="alternations, 1..50")
    parser.add_argument("--out", type=Path, default=Path("bench-out/kernels.json"))
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.measure:
        print(json.dumps(measure()))
        return 0
    if not 1 <= args.rounds <= 50:
        parser.error(f"--rounds: 1..50, got {args.rounds}")
    load_before = os.getloadavg()
    report = compare(args.baseline, args.rounds)
    report |= {
        "load_average": {"before": load_before, "after": os.getloadavg()},
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
    }
    print(f"{'case':28s} {'median: baseline':>16s} {'current':>9s} {'ratio':>6s}   best ratio")
    for case, row in report["cases"].items():
        unit = "us" if case.startswith("solve") else "ms"
        print(
            f"{case:28s} {row['baseline']:14.2f}{unit} {row['current']:7.2f}{unit} "
            f"{row['ratio']:6.3f}   {row['best_ratio']:6.3f}"
        )
    print(f"load average before {load_before}, after {os.getloadavg()}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
