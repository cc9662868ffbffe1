"""The core's ``ddc`` subcommands: simulate, bench, reproduce.

The ``ddc`` command itself (``ddc_cli``) composes these with ``serve`` and ``dashboard``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = ["add_commands", "config_from_args"]


def _add_simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", choices=["pid", "mpc1", "mpc2"], default="pid")
    p.add_argument("--plant", choices=["ideal", "hydraulic", "lag"], default="ideal")
    p.add_argument("--tau-f", type=float,
                   help="force lag tau_f of --plant lag in s (default 0.008)")
    p.add_argument("--plant-step", type=float, help="integration step in s")
    p.add_argument("--duration", type=float, help="simulated time in s (default: trajectory)")
    p.add_argument("--trajectory", type=Path, help="CSV of t_s,x_m samples")
    p.add_argument("--output-rate", type=float, help="time series rate in Hz (default 100)")
    g = p.add_argument_group("PID+FSA")
    g.add_argument("--w4", type=float, help="FSA weight on shift loss, N/J (default 0)")
    g.add_argument("--kc", type=float, help="PID overall gain Kc in N/m (default 40e6)")
    g.add_argument("--kp", type=float, help="proportional factor Kp (default 1)")
    g.add_argument("--ki", type=float, help="integral factor Ki in 1/s (default 1)")
    g.add_argument("--kd", type=float, help="derivative factor Kd in s (default 0.5)")
    g.add_argument("--tau-d", type=float, help="derivative filter time in s")
    g.add_argument("--pid-ts", type=float, help="PID sample time in s (default 0.001)")
    g.add_argument("--fsa-period", type=float, help="FSA period in s (default 0.05)")
    g = p.add_argument_group("MPC")
    g.add_argument("--w1", type=float, help="MPC1 weight on energy (default 0)")
    g.add_argument("--w2", type=float, help="MPC1 weight on squared position error")
    g.add_argument("--delta-mm", type=float, help="MPC2 tracking bound in mm (default 3)")
    g.add_argument("--th", type=float, help="prediction horizon T_H in s (default 0.5)")
    g.add_argument("--ts", type=float, help="MPC sample time T_s in s (default 0.1)")
    g.add_argument("--solver", choices=["exact", "de"], help="integer solver (default exact)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--csv", type=Path, help="write the time series to this CSV file")
    p.add_argument("--plot", type=Path, help="write a PNG of position, level, pressures, power")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace):
    """Build a :class:`~ddc_core.config.SimulationConfig` from parsed ``simulate`` flags."""
    from .config import SimulationConfig
    from .trajectory import read_trajectory_csv

    # Flag -> controller field, per controller; the value is scaled into SI where needed.
    pick = {
        "pid": {"w4": "w4", "kc": "kc", "kp": "kp", "ki": "ki", "kd": "kd", "tau_d": "tau_d_s",
                "pid_ts": "sample_time_s", "fsa_period": "fsa_period_s"},
        "mpc1": {"w1": "w1", "w2": "w2", "th": "horizon_s", "ts": "sample_time_s",
                 "solver": "solver"},
        "mpc2": {"delta_mm": "delta_m", "th": "horizon_s", "ts": "sample_time_s",
                 "solver": "solver"},
    }
    scale = {"delta_mm": 1e-3}
    chosen = pick[args.controller]
    controller = {"kind": args.controller}
    for flag, field in chosen.items():
        if getattr(args, flag) is not None:
            controller[field] = getattr(args, flag) * scale.get(flag, 1)
    every_flag = {flag for fields in pick.values() for flag in fields}
    foreign = sorted(f for f in every_flag - set(chosen) if getattr(args, f) is not None)
    if foreign:
        names = ", ".join("--" + f.replace("_", "-") for f in foreign)
        raise InputError(f"{names}: not a parameter of --controller {args.controller}")
    data: dict[str, Any] = {"controller": controller, "plant": {"kind": args.plant}}
    if args.plant_step is not None:
        data["plant"]["step_s"] = args.plant_step
    if args.tau_f is not None:
        if args.plant != "lag":
            raise InputError(f"--tau-f: only for --plant lag (got --plant {args.plant})")
        data["plant"]["tau_f_s"] = args.tau_f
    if args.duration is not None:
        data["duration_s"] = args.duration
    if args.output_rate is not None:
        data["output_rate_hz"] = args.output_rate
    if args.trajectory is not None:
        if not args.trajectory.is_file():
            raise InputError(f"--trajectory: no such file {args.trajectory}")
        try:
            data["trajectory"] = read_trajectory_csv(args.trajectory)
        except ValueError as exc:
            raise InputError(str(exc)) from exc
    return SimulationConfig.model_validate(data)


class _ProgressBar:
    def __init__(self, stream):
        self.stream = stream

    def __call__(self, fraction: float) -> None:
        filled = int(fraction * 40)
        self.stream.write(f"\r[{'#' * filled}{'.' * (40 - filled)}] {fraction * 100:5.1f}%")
        if fraction >= 1.0:
            self.stream.write("\n")
        self.stream.flush()


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .simulation import simulate

    config = config_from_args(args)
    show = not args.no_progress and sys.stderr.isatty()
    result = simulate(config, progress=_ProgressBar(sys.stderr) if show else None)
    if args.csv:
        args.csv.write_text(result.timeseries_csv())
    if args.plot:
        from .plotting import plot_run

        plot_run(result, args.plot)
    if args.json:
        print(json.dumps(result.summary(), indent=2))
    else:
        m = result.metrics
        print(f"{result.status}: {result.message}")
        print(f"e_mse {m.e_mse_mm2:.3f} mm^2  e_rms {m.e_rms_mm:.3f} mm  e_max {m.e_max_mm:.3f} mm")
        print(f"P_used {m.p_used_kw:.3f} kW  E_used {m.e_used_kj:.1f} kJ  "
              f"N_shift {m.n_shift}  valve switchings {m.valve_switchings}")
        print(f"wall {m.wall_time_s:.3f} s  real-time factor {m.real_time_factor:.0f}x")
    return 0 if result.status != "stroke_exceeded" else 1


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce

    bar = _ProgressBar(sys.stderr) if sys.stderr.isatty() else None
    rep = reproduce(args.out, quick=args.quick, workers=args.workers,
                    progress=(lambda done, total: bar(done / total)) if bar else None)
    print(f"wrote {rep.out_dir / 'report.md'} in {rep.elapsed_s:.1f} s")
    if rep.quick:
        print("smoke test (--quick): the verdicts below are indicative only")
    for claim in rep.claims:
        print(f"claim {claim.number}: {'reproduced' if claim.reproduced else 'NOT reproduced'}"
              f"{' (indicative)' if claim.indicative else ''} - {claim.evidence}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from .mpc.bench import run_and_write

    return run_and_write(args.out, quick=args.quick)


def add_commands(sub) -> None:
    """Register the core's subcommands on ``sub`` (an argparse subparsers object)."""
    p = sub.add_parser("simulate", help="run one closed-loop simulation")
    _add_simulate_args(p)
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("reproduce", help="reproduce the paper's studies and Table 3")
    p.add_argument("--out", type=Path, required=True, help="output folder for the report")
    p.add_argument("--quick", action="store_true", help="small grids on an 8 s trajectory")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser("calibrate", help="fit config fields to measured metrics (CSV)")
    from .calibrate import add_calibrate_args

    add_calibrate_args(p)
    p = sub.add_parser("bench", help="benchmark the exact MPC solver against DE and enumeration")
    p.add_argument("--quick", action="store_true",
                   help="N in {5, 10}, 10 s runs, one sampled step (seconds, not minutes)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results"),
                   help="folder for solver.json and solver.md (default benchmarks/results)")
    p.set_defaults(func=_cmd_bench)
