"""The cost model against measured work: estimate and CPU seconds per config, side by side.

For each config of a grid (force levels 8..4,096, horizons N = 1..50, both solvers, MPC1
and MPC2, every plant, and PID+FSA) a short run (``--steps`` controller steps on a move
that starts at once) is simulated in this process and its CPU seconds measured
(:func:`ddc_core.cost.measured_work_s`); :func:`ddc_core.cost.estimate_cost` prices the
same config. A config whose estimate is above ``--cap-s`` is not run: its estimate alone
is printed (the server refuses such a run, or stops it at its wall-clock limit). The
table gives estimate / measured per config and the worst factor either way; the JSON goes
to ``benchmarks/results/cost.json``.

Usage: ``python benchmarks/cost.py [--steps 3] [--cap-s 5] [--out FILE]`` from the
repository root, with the kernels cached (``ddc warmup``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

from ddc_core.cost import calibration_grid, estimate_cost, measured_work_s, short_run, warm_up

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3, help="controller steps per config")
    parser.add_argument("--cap-s", type=float, default=5.0, help="skip configs priced above")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/cost.json")
    args = parser.parse_args()
    warm_up()
    rows = []
    print(f"{'config':<44} {'estimate s':>11} {'measured s':>11} {'ratio':>7}")
    for name, body in calibration_grid():
        config = short_run(body, args.steps)
        estimate = estimate_cost(config).work_s
        measured = measured_work_s(config) if estimate <= args.cap_s else None
        ratio = estimate / measured if measured else None
        rows.append(
            {"config": name, "estimate_s": estimate, "measured_s": measured, "ratio": ratio}
        )
        shown = f"{measured:11.4f} {ratio:7.2f}" if measured else f"{'not run':>11} {'':>7}"
        print(f"{name:<44} {estimate:11.4g} {shown}", flush=True)
    ratios = [r["ratio"] for r in rows if r["ratio"]]
    worst = max(max(ratios), 1 / min(ratios))
    print(f"worst factor either way: {worst:.2f} over {len(ratios)} measured configs")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "steps": args.steps,
        "cap_s": args.cap_s,
        "worst_factor": worst,
        "load_average": os.getloadavg(),
        "machine": platform.platform(),
        "rows": rows,
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
