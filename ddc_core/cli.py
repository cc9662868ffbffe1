"""The core's ``ddc`` subcommands: simulate, reproduce, bench, warmup.

The ``ddc`` command itself (``ddc_cli``) composes these with ``serve`` and ``dashboard``.
Building the parser imports pydantic and the config models only; numba, scipy and
matplotlib load when a command runs. Every user error raises :class:`InputError` (one
line naming the flag, in the units typed; ``ddc`` exits 2) before any long work starts.
"""

from __future__ import annotations

import argparse
import json
import math
import operator
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = ["HelpFormatter", "add_commands", "config_from_args", "reach_warnings"]

MAX_WORKERS = 64


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each flag's default, unless it has none or its help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default in (None, False) or "default" in text:
            return text
        return super()._get_help_string(action)


@dataclass(frozen=True)
class _Flag:
    """A ``simulate`` flag that sets one config field: ``value * scale`` in SI."""

    field: str
    help: str
    unit: str = ""
    scale: float = 1.0

    def model_field(self, model: Any) -> Any:
        return model.model_fields[self.field.rpartition(".")[2]]


_PID = {
    "w4": _Flag("w4", "FSA weight on shift loss", "N/J"),
    "kc": _Flag("kc", "PID overall gain Kc", "N/m"),
    "kp": _Flag("kp", "proportional factor Kp"),
    "ki": _Flag("ki", "integral factor Ki", "1/s"),
    "kd": _Flag("kd", "derivative factor Kd", "s"),
    "tau_d": _Flag("tau_d_s", "derivative filter time tau_d", "s"),
    "pid_ts": _Flag("sample_time_s", "PID sample time", "s"),
    "fsa_period": _Flag("fsa_period_s", "FSA period", "s"),
}
_MPC = {
    "th": _Flag("horizon_s", "prediction horizon T_H", "s"),
    "ts": _Flag("sample_time_s", "MPC sample time T_s", "s"),
}
_MPC1 = {"w1": _Flag("w1", "MPC1 weight on energy"),
         "w2": _Flag("w2", "MPC1 weight on squared position error", "1/s^2"), **_MPC}
_MPC2 = {"delta_mm": _Flag("delta_m", "MPC2 tracking bound delta", "mm", 1e-3), **_MPC}
_CONTROLLER_FLAGS = {"pid": _PID, "mpc1": _MPC1, "mpc2": _MPC2}
_RUN_FLAGS = {
    "plant_step": _Flag("plant.step_s", "integration step (default 1 ms ideal, 0.2 ms "
                        "hydraulic)", "s"),
    "duration": _Flag("duration_s", "simulated time (default the trajectory's)", "s"),
    "output_rate": _Flag("output_rate_hz", "time series rate", "Hz"),
}


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _models() -> dict[str, Any]:
    from .config import Mpc1Config, Mpc2Config, PidFsaConfig, PlantConfig, SimulationConfig

    return {"pid": PidFsaConfig, "mpc1": Mpc1Config, "mpc2": Mpc2Config,
            "plant": PlantConfig, "run": SimulationConfig}


def _flag_help(flag: _Flag, model: Any) -> str:
    default = flag.model_field(model).default
    unit = f" {flag.unit}" if flag.unit else ""
    if default is None or "default" in flag.help:
        return flag.help + (f", in{unit}" if unit else "")
    return f"{flag.help} (default {default / flag.scale:g}{unit})"


def _add_simulate_args(p: argparse.ArgumentParser) -> None:
    models = _models()
    p.add_argument("--config", type=Path,
                   help="JSON of a run config, or a --json output; the flags below override it")
    p.add_argument("--controller", choices=["pid", "mpc1", "mpc2"],
                   help="controller (default pid, or the --config's)")
    p.add_argument("--plant", choices=["ideal", "hydraulic"],
                   help="plant model (default ideal, or the --config's)")
    for name, flag in _RUN_FLAGS.items():
        model = models["plant" if name == "plant_step" else "run"]
        p.add_argument(_option(name), type=float, help=_flag_help(flag, model))
    p.add_argument("--trajectory", type=Path,
                   help="CSV of t_s,x_m rows (optional header and # comments)")
    seen: set[str] = set()
    for title, kinds in (("PID+FSA", ["pid"]), ("MPC", ["mpc1", "mpc2"])):
        group = p.add_argument_group(title)
        for kind in kinds:
            for name, flag in _CONTROLLER_FLAGS[kind].items():
                if name not in seen:
                    seen.add(name)
                    group.add_argument(_option(name), type=float,
                                       help=_flag_help(flag, models[kind]))
        if title == "MPC":
            group.add_argument("--solver", choices=["exact", "de"],
                               help="integer solver (default exact)")
    p.add_argument("--json", action="store_true",
                   help="print the resolved config and the summary as JSON")
    p.add_argument("--csv", type=Path, help="write the time series to this .csv file")
    p.add_argument("--plot", type=Path,
                   help="write a figure of position, level, pressures and power (.png, .pdf, "
                        ".svg, ...)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


_BOUNDS = {"gt": (">", operator.gt), "ge": (">=", operator.ge), "lt": ("<", operator.lt),
           "le": ("<=", operator.le)}


def _check_range(option: str, value: float, flag: _Flag, field: Any) -> None:
    """Refuse ``value`` outside the field's bounds, stated in the flag's own units."""
    bounds, ok = [], math.isfinite(value)
    for item in field.metadata:
        for attr, (sign, holds) in _BOUNDS.items():
            limit = getattr(item, attr, None)
            if limit is not None:
                bounds.append(f"{sign} {limit / flag.scale:g}")
                ok = ok and holds(value, limit / flag.scale)
    if not ok:
        unit = f" {flag.unit}" if flag.unit else ""
        allowed = " and ".join(bounds) or "finite"
        raise InputError(f"{option}: must be {allowed}{unit}, got {value:g}")


def _read_config_file(path: Path) -> dict[str, Any]:
    """The run config of a ``--config`` file: a config, or a ``--json`` output with one."""
    if not path.is_file():
        raise InputError(f"--config: no such file {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"--config {path}:{exc.lineno}: not JSON ({exc.msg})") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--config {path}: cannot read it ({exc})") from exc
    if isinstance(data, dict) and isinstance(data.get("config"), dict):
        data = data["config"]
    if not isinstance(data, dict):
        raise InputError(f"--config {path}: expected a JSON object of a run config")
    return data


def _section(data: dict[str, Any], key: str, path: Path | None) -> dict[str, Any]:
    """A copy of the ``key`` object of a ``--config`` file's data (empty when absent)."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InputError(f"--config {path}: {key} must be a JSON object, got {value!r}")
    return dict(value)


def config_from_args(args: argparse.Namespace):
    """Build a :class:`~ddc_core.config.SimulationConfig` from parsed ``simulate`` flags.

    Raises
    ------
    InputError
        A flag out of its range (in its own units), a flag of another controller, or an
        unreadable ``--config`` or ``--trajectory`` file.
    pydantic.ValidationError
        A combination the config refuses (naming the field).
    """
    from .config import SimulationConfig, SystemConfig
    from .trajectory import read_trajectory_csv

    data = _read_config_file(args.config) if args.config else {}
    base = _section(data, "controller", args.config)
    kind = args.controller or base.get("kind", "pid")
    controller = dict(base) if base.get("kind", "pid") == kind else {}
    controller["kind"] = kind
    models = _models()
    foreign = sorted(name for flags in _CONTROLLER_FLAGS.values() for name in flags
                     if name not in _CONTROLLER_FLAGS[kind] and getattr(args, name) is not None)
    if kind == "pid" and args.solver is not None:
        foreign.append("solver")
    if foreign:
        names = ", ".join(_option(name) for name in sorted(set(foreign)))
        raise InputError(f"{names}: not a parameter of --controller {kind}")
    for name, flag in _CONTROLLER_FLAGS[kind].items():
        value = getattr(args, name)
        if value is not None:
            _check_range(_option(name), value, flag, flag.model_field(models[kind]))
            controller[flag.field] = value * flag.scale
    if args.solver is not None:
        controller["solver"] = args.solver
    data["controller"] = controller
    plant = _section(data, "plant", args.config)
    if args.plant is not None and plant.get("kind", "ideal") != args.plant:
        plant = {"kind": args.plant}
    for name, flag in _RUN_FLAGS.items():
        value = getattr(args, name)
        if value is None:
            continue
        model = models["plant" if name == "plant_step" else "run"]
        _check_range(_option(name), value, flag, flag.model_field(model))
        if name == "plant_step":
            plant = {**plant, "step_s": value}
        else:
            data[flag.field] = value
    data["plant"] = plant
    if args.trajectory is not None:
        if not args.trajectory.is_file():
            raise InputError(f"--trajectory: no such file {args.trajectory}")
        stroke = SystemConfig.model_validate(data.get("system", {})).stroke_limit_m
        try:
            data["trajectory"] = read_trajectory_csv(args.trajectory, stroke_limit_m=stroke)
        except ValueError as exc:
            raise InputError(f"--trajectory {exc}") from exc
    return SimulationConfig.model_validate(data)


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
    for (t, x), limit, side in ((max(reached, key=lambda p: p[1]), rest.max(), "largest"),
                                (min(reached, key=lambda p: p[1]), rest.min(), "least")):
        if (x - limit) * (1 if side == "largest" else -1) > 1e-12:
            warnings.append(
                f"the reference reaches {x * 1e3:+.1f} mm at t = {t:g} s, beyond the "
                f"{side} force's rest position {limit * 1e3:+.1f} mm (F/K): the drive cannot "
                f"hold it there, expect a large tracking error")
    return warnings


def _check_output_file(option: str, path: Path | None, suffixes: set[str]) -> None:
    """Refuse an output path that could not be written after the run."""
    if path is None:
        return
    if path.suffix.lower() not in suffixes:
        shown = f"'{path.suffix}'" if path.suffix else "none"
        allowed = ", ".join(sorted(suffixes))
        raise InputError(f"{option} {path}: unsupported extension ({shown}); use "
                         f"{'one of ' if len(suffixes) > 1 else ''}{allowed}")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    folder = path.parent
    if not folder.is_dir():
        raise InputError(f"{option} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{option} {path}: folder {folder} is not writable")


def _check_output_folder(path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise InputError(f"--out {path}: is a file; give a folder (created if missing)")


def _plot_suffixes() -> set[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return {"." + name for name in FigureCanvasBase.get_supported_filetypes()}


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
    config = config_from_args(args)
    _check_output_file("--csv", args.csv, {".csv"})
    if args.plot is not None:
        _check_output_file("--plot", args.plot, _plot_suffixes())
    warnings = reach_warnings(config)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    from .simulation import simulate
    from .warmup import tasks_for, warm

    warm(tasks_for(config.plant.kind, config.controller.kind), sys.stderr)
    show = not args.no_progress and sys.stderr.isatty()
    result = simulate(config, progress=_ProgressBar(sys.stderr) if show else None)
    if args.csv:
        args.csv.write_text(result.timeseries_csv())
    if args.plot:
        from .plotting import plot_run

        plot_run(result, args.plot)
    if args.json:
        print(json.dumps({"config": config.model_dump(mode="json"), **result.summary(),
                          "warnings": warnings}, indent=2))
    else:
        m = result.metrics
        print(f"{result.status}: {result.message}")
        print(f"e_mse {m.e_mse_mm2:.3f} mm^2  e_rms {m.e_rms_mm:.3f} mm  e_max {m.e_max_mm:.3f} mm")
        print(f"P_used {m.p_used_kw:.3f} kW  E_used {m.e_used_kj:.1f} kJ  "
              f"N_shift {m.n_shift}  valve switchings {m.valve_switchings}")
        print(f"wall {m.wall_time_s:.3f} s  real-time factor {m.real_time_factor:.0f}x")
    return 0 if result.status != "stroke_exceeded" else 1


def _cmd_reproduce(args: argparse.Namespace) -> int:
    _check_output_folder(args.out)
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise InputError(f"--workers: must be 1..{MAX_WORKERS}, got {args.workers}")
    from .reproduce import reproduce
    from .warmup import TASKS, warm

    warm(TASKS, sys.stderr)
    bar = _ProgressBar(sys.stderr) if sys.stderr.isatty() else None
    rep = reproduce(args.out, quick=args.quick, workers=args.workers,
                    progress=(lambda done, total: bar(done / total)) if bar else None)
    print(f"wrote {rep.out_dir / 'report.md'} in {rep.elapsed_s:.1f} s")
    for claim in rep.claims:
        print(f"claim {claim.number}: {'reproduced' if claim.reproduced else 'NOT reproduced'}"
              f" - {claim.evidence}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    _check_output_folder(args.out)
    from .mpc.bench import run_and_write
    from .warmup import TASKS, warm

    warm(TASKS, sys.stderr)
    return run_and_write(args.out, quick=args.quick)


def _cmd_warmup(args: argparse.Namespace) -> int:
    from .warmup import TASKS, cache_folder, warm

    total = warm(TASKS, sys.stderr, only_cold=False, notice="compiling solver kernels...")
    print(f"kernels ready in {total:.1f} s; numba cache: {cache_folder()}")
    return 0


def add_commands(sub, formatter: type[argparse.HelpFormatter] = HelpFormatter) -> None:
    """Register the core's subcommands on ``sub`` (an argparse subparsers object)."""
    p = sub.add_parser("simulate", help="run one closed-loop simulation",
                       formatter_class=formatter)
    _add_simulate_args(p)
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("reproduce", help="reproduce the paper's studies and Table 3",
                       formatter_class=formatter)
    p.add_argument("--out", type=Path, required=True,
                   help="output folder for the report (created if missing)")
    p.add_argument("--quick", action="store_true", help="small grids on an 8 s trajectory")
    p.add_argument("--workers", type=int,
                   help=f"worker processes, 1..{MAX_WORKERS} (default: one per core)")
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser("bench", help="benchmark the exact MPC solver against DE and enumeration",
                       formatter_class=formatter)
    p.add_argument("--quick", action="store_true",
                   help="N in {5, 10}, 10 s runs, one sampled step (seconds, not minutes)")
    p.add_argument("--out", type=Path, default=Path("bench-out"),
                   help="folder for solver.json and solver.md; benchmarks/results refreshes "
                        "the committed numbers")
    p.set_defaults(func=_cmd_bench)
    from .warmup import TASKS

    p = sub.add_parser("warmup", help="compile every solver kernel now (first runs skip it)",
                       formatter_class=formatter,
                       description="Compile every numba kernel that simulate, serve and the "
                                   "dashboard use into numba's on-disk cache (NUMBA_CACHE_DIR, "
                                   "or __pycache__ beside the sources): "
                                   + "; ".join(task.name for task in TASKS) + ".")
    p.set_defaults(func=_cmd_warmup)
