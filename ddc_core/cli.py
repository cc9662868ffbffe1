"""The core's ``ddc`` subcommands: simulate, reproduce, calibrate, bench, study, warmup.

The ``ddc`` command itself (``ddc_cli``) composes these with ``serve`` and ``dashboard``.
Building the parser imports pydantic and the config models only; numba, scipy and
matplotlib load when a command runs. Every user error raises :class:`InputError` (one
line naming the flag, in the units typed; ``ddc`` exits 2) before any long work starts.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

from .errors import InputError
from .progress import Progress, add_progress_arg
from .simulate_args import add_simulate_args, config_from_args, price_run
from .units import MM_PER_M

__all__ = ["HelpFormatter", "add_commands", "config_from_args", "reach_warnings"]

MAX_WORKERS = 64


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each flag's default, unless it has none or its help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default in (None, False) or "default" in text:
            return text
        return super()._get_help_string(action)


def reach_warnings(config) -> list[str]:
    """Where the reference goes beyond what the largest (or least) force can hold.

    The load rests at ``F / K`` under a constant force, so a reference beyond the rest
    positions of levels 1 and K cannot be held; the run still goes ahead.
    """
    from .levels import ForceLevels

    rest = ForceLevels.from_system(config.system).steady_positions_m()
    traj = config.trajectory
    if traj.samples is not None:
        points = list(traj.samples)
    else:
        points, t = [(0.0, traj.start_m)], 0.0
        for segment in traj.resolved_segments():
            t += segment.duration_s
            points.append((t, segment.target_m))  # where the move arrives
    end = config.duration_s if config.duration_s is not None else math.inf
    reached = [(t, x) for t, x in points if t <= end]
    warnings = []
    for (t, x), limit, side in (
        (max(reached, key=lambda p: p[1]), rest.max(), "largest"),
        (min(reached, key=lambda p: p[1]), rest.min(), "least"),
    ):
        if (x - limit) * (1 if side == "largest" else -1) > 1e-12:
            warnings.append(
                f"the reference reaches {x * MM_PER_M:+.1f} mm at t = {t:g} s, beyond the "
                f"{side} force's rest position {limit * MM_PER_M:+.1f} mm (F/K): the drive cannot "
                f"hold it there, expect a large tracking error"
            )
    return warnings


def _check_output_file(
    option: str, path: Path | None, suffixes: set[str], create_folder: bool = False
) -> None:
    """Refuse an output path that could not be written after the run (tried, not guessed).

    With ``create_folder`` its folder is made if missing, as ``--out`` folders are.
    """
    if path is None:
        return
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    if path.suffix.lower() not in suffixes:
        shown = f"'{path.suffix}'" if path.suffix else "none"
        allowed = ", ".join(sorted(suffixes))
        raise InputError(
            f"{option} {path}: unsupported extension ({shown}); use "
            f"{'one of ' if len(suffixes) > 1 else ''}{allowed}"
        )
    folder = path.parent
    if create_folder:
        _make_folder(option, path, folder)
    elif not folder.is_dir():
        raise InputError(f"{option} {path}: folder {folder} does not exist")
    existed = path.exists()
    try:
        path.open("a").close()
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot write it ({exc.strerror or exc})") from None
    if not existed:
        path.unlink()


def _make_folder(option: str, shown: Path, folder: Path) -> None:
    """Create ``folder`` (and its parents), or say in one line why it cannot be."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        blocking = next((p for p in (folder, *folder.parents) if p.exists()), None)
        if blocking is not None and not blocking.is_dir():
            raise InputError(f"{option} {shown}: {blocking} is a file, not a folder") from None
        raise InputError(
            f"{option} {shown}: cannot create folder {folder} ({exc.strerror or exc})"
        ) from None


def _check_output_folder(path: Path) -> None:
    """Create the ``--out`` folder now and check it takes files, before any long work."""
    if path.exists() and not path.is_dir():
        raise InputError(f"--out {path}: is a file; give a folder (created if missing)")
    _make_folder("--out", path, path)
    try:
        tempfile.TemporaryFile(dir=path).close()
    except OSError as exc:
        raise InputError(
            f"--out {path}: cannot write in this folder ({exc.strerror or exc})"
        ) from None


def _plot_suffixes() -> set[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return {"." + name for name in FigureCanvasBase.get_supported_filetypes()}


def _cmd_simulate(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    long_run = price_run(config, args.force)
    if long_run:
        print(f"warning: {long_run}", file=sys.stderr)
    _check_output_file("--csv", args.csv, {".csv"})
    if args.plot is not None:
        _check_output_file("--plot", args.plot, _plot_suffixes())
    from .warmup import tasks_for, warm

    warm(tasks_for(config.plant.kind, config.controller.kind, config.sensed), sys.stderr)
    warnings = reach_warnings(config)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    from .simulation import simulate

    with Progress(sys.stderr, args.progress, "simulate") as progress:
        result = simulate(config, progress=progress)
    if args.csv:
        args.csv.write_text(result.timeseries_csv())
    if args.plot:
        from .plotting import plot_run

        plot_run(result, args.plot)
    if args.json:
        print(
            json.dumps(
                {
                    "config": config.model_dump(mode="json"),
                    **result.summary(),
                    "warnings": warnings,
                },
                indent=2,
            )
        )
    else:
        m = result.metrics
        print(f"{result.status}: {result.message}")
        print(f"e_mse {m.e_mse_mm2:.3f} mm^2  e_rms {m.e_rms_mm:.3f} mm  e_max {m.e_max_mm:.3f} mm")
        print(
            f"P_used {m.p_used_kw:.3f} kW  E_used {m.e_used_kj:.1f} kJ  "
            f"N_shift {m.n_shift}  valve switchings {m.valve_switchings}"
        )
        print(f"wall {m.wall_time_s:.3f} s  real-time factor {m.real_time_factor:.0f}x")
    return 0 if result.status != "stroke_exceeded" else 1


def _cmd_reproduce(args: argparse.Namespace) -> int:
    _check_output_folder(args.out)
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise InputError(f"--workers: must be 1..{MAX_WORKERS}, got {args.workers}")
    from .warmup import TASKS, warm

    warm(TASKS, sys.stderr)
    from .reproduce.run import reproduce

    with Progress(sys.stderr, args.progress, "reproduce") as progress:
        rep = reproduce(
            args.out,
            quick=args.quick,
            workers=args.workers,
            progress=lambda done, total: progress(done / total),
        )
    print(f"wrote {rep.out_dir / 'report.md'} in {rep.elapsed_s:.1f} s")
    if rep.quick:
        print("smoke test (--quick): the verdicts below are indicative only")
    for claim in rep.claims:
        print(
            f"claim {claim.number}: {'reproduced' if claim.reproduced else 'NOT reproduced'}"
            f"{' (indicative)' if claim.indicative else ''} - {claim.evidence}"
        )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    _check_output_file("--out", args.out, {".json"}, create_folder=True)
    from .warmup import TASKS, warm

    warm(TASKS, sys.stderr)
    from .bench.solver import run_and_write

    missed = run_and_write(args.out, quick=args.quick, cold=args.cold)
    return 0 if args.no_fail else missed


def _cmd_warmup(args: argparse.Namespace) -> int:
    from .warmup import TASKS, cache_folder, warm

    total = warm(TASKS, sys.stderr, only_cold=False, notice="compiling solver kernels...")
    print(f"kernels ready in {total:.1f} s; numba cache: {cache_folder()}")
    return 0


def add_commands(sub, formatter: type[argparse.HelpFormatter] = HelpFormatter) -> None:
    """Register the core's subcommands on ``sub`` (an argparse subparsers object)."""
    p = sub.add_parser("simulate", help="run one closed-loop simulation", formatter_class=formatter)
    add_simulate_args(p)
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser(
        "reproduce", help="reproduce the paper's studies and Table 3", formatter_class=formatter
    )
    p.add_argument(
        "--out", type=Path, required=True, help="output folder for the report (created if missing)"
    )
    p.add_argument("--quick", action="store_true", help="small grids on an 8 s trajectory")
    p.add_argument(
        "--workers", type=int, help=f"worker processes, 1..{MAX_WORKERS} (default: one per core)"
    )
    add_progress_arg(p)
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser(
        "calibrate", help="fit config fields to measured metrics (CSV)", formatter_class=formatter
    )
    from .calibrate_cli import add_calibrate_args

    add_calibrate_args(p)
    p = sub.add_parser(
        "bench",
        help="benchmark the exact MPC solver against DE and enumeration",
        formatter_class=formatter,
        epilog="exit status: 0 every timing target met; 1 a target missed (the numbers are "
        "written all the same; a loaded machine misses them often); 2 bad input. With "
        "--no-fail: 0 whenever the benchmark ran.",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="N in {5, 10}, 10 s runs, one sampled step (seconds, not minutes); "
        "with --cold: 50 problems per case, 10 s runs",
    )
    p.add_argument(
        "--cold",
        action="store_true",
        help="real-time benchmark: seeded cold problems at N = 10 and 20, the "
        "N = 50 closed loop at T_s = 0.02 s with and without a 20 ms budget, "
        "the N = 5 median, SCIP side by side if installed",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON file, Markdown written beside it, its folder created if missing "
        "(default bench-out/solver[_cold][_quick].json)",
    )
    p.add_argument(
        "--no-fail",
        action="store_true",
        help="measure only: exit 0 even when a timing target is missed",
    )
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser(
        "study", help="a paired Monte Carlo study of model mismatch", formatter_class=formatter
    )
    from .study.cli import add_study_args

    add_study_args(p)
    from .warmup import TASKS

    p = sub.add_parser(
        "warmup",
        help="compile every solver kernel now (first runs skip it)",
        formatter_class=formatter,
        description="Compile every numba kernel that simulate, serve and the "
        "dashboard use into numba's on-disk cache (NUMBA_CACHE_DIR, "
        "or __pycache__ beside the sources): " + "; ".join(task.name for task in TASKS) + ".",
    )
    p.set_defaults(func=_cmd_warmup)
