"""The ``ddc simulate`` flags: their table, help texts, range checks and the config they build.

Each numeric flag sets one config field (``value * scale`` in SI) and takes its default and
bounds from that field, so the help shows the model's defaults and an out-of-range value is
refused in the units typed (``--delta-mm: must be > 0 and <= 500 mm, got -3``).
"""

from __future__ import annotations

import argparse
import json
import math
import operator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError
from .progress import add_progress_arg
from .units import MM_PER_M

__all__ = ["add_simulate_args", "config_from_args", "price_run", "LONG_RUN_WARNING_S"]

LONG_RUN_WARNING_S = 30.0
"""``ddc simulate`` warns when a run is priced above this many CPU seconds."""
_COUNTABLE = 2.0**53  # steps beyond this cannot be counted in a float: no run, forced or not
_FLAG_OF_FIELD = {
    "plant.step_s": "--plant-step",
    "duration_s": "--duration",
    "controller.horizon_s": "--th",
    "system.chamber_areas_m2": "--config's system",
    "controller.de_maxiter": "--config's controller.de_maxiter",
}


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
    "time_budget": _Flag("time_budget_s", "wall time per MPC step, the solver's best by then", "s"),
}
_MPC1 = {
    "w1": _Flag("w1", "MPC1 weight on energy"),
    "w2": _Flag("w2", "MPC1 weight on squared position error", "1/s^2"),
    **_MPC,
}
_MPC2 = {"delta_mm": _Flag("delta_m", "MPC2 tracking bound delta", "mm", 1 / MM_PER_M), **_MPC}
_CONTROLLER_FLAGS = {"pid": _PID, "mpc1": _MPC1, "mpc2": _MPC2}
_RUN_FLAGS = {
    "plant_step": _Flag(
        "plant.step_s", "integration step (default 1 ms ideal, 0.2 ms hydraulic)", "s"
    ),
    "tau_f": _Flag("plant.tau_f_s", "force lag tau_f of --plant lag", "s"),
    "duration": _Flag("duration_s", "simulated time (default the trajectory's)", "s"),
    "output_rate": _Flag("output_rate_hz", "time series rate", "Hz"),
}


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _models() -> dict[str, Any]:
    from .config import Mpc1Config, Mpc2Config, PidFsaConfig, PlantConfig, SimulationConfig

    return {
        "pid": PidFsaConfig,
        "mpc1": Mpc1Config,
        "mpc2": Mpc2Config,
        "plant": PlantConfig,
        "run": SimulationConfig,
    }


def _flag_help(flag: _Flag, model: Any) -> str:
    default = flag.model_field(model).default
    unit = f" {flag.unit}" if flag.unit else ""
    if default is None or "default" in flag.help:
        return flag.help + (f", in{unit}" if unit else "")
    return f"{flag.help} (default {default / flag.scale:g}{unit})"


def add_simulate_args(p: argparse.ArgumentParser) -> None:
    """The ``simulate`` flags, each with its default and unit from the config models."""
    models = _models()
    p.add_argument(
        "--config",
        type=Path,
        help="JSON of a run config, or a --json output; the flags below override it",
    )
    p.add_argument(
        "--controller",
        choices=["pid", "mpc1", "mpc2"],
        help="controller (default pid, or the --config's)",
    )
    p.add_argument(
        "--plant",
        choices=["ideal", "hydraulic", "lag"],
        help="plant model (default ideal, or the --config's)",
    )
    for name, flag in _RUN_FLAGS.items():
        model = models["plant" if flag.field.startswith("plant.") else "run"]
        p.add_argument(_option(name), type=float, help=_flag_help(flag, model))
    p.add_argument(
        "--trajectory", type=Path, help="CSV of t_s,x_m rows (optional header and # comments)"
    )
    seen: set[str] = set()
    for title, kinds in (("PID+FSA", ["pid"]), ("MPC", ["mpc1", "mpc2"])):
        group = p.add_argument_group(title)
        for kind in kinds:
            for name, flag in _CONTROLLER_FLAGS[kind].items():
                if name not in seen:
                    seen.add(name)
                    group.add_argument(
                        _option(name), type=float, help=_flag_help(flag, models[kind])
                    )
        if title == "MPC":
            group.add_argument(
                "--solver", choices=["exact", "de"], help="integer solver (default exact)"
            )
    p.add_argument(
        "--json", action="store_true", help="print the resolved config and the summary as JSON"
    )
    p.add_argument("--csv", type=Path, help="write the time series to this .csv file")
    p.add_argument(
        "--plot",
        type=Path,
        help="write a figure of position, level, pressures and power (.png, .pdf, .svg, ...)",
    )
    add_progress_arg(p)
    p.add_argument(
        "--force",
        action="store_true",
        help="run even when the estimate is above the job API's default budget "
        "(plant and controller steps, CPU seconds, memory)",
    )


_BOUNDS = {
    "gt": (">", operator.gt),
    "ge": (">=", operator.ge),
    "lt": ("<", operator.lt),
    "le": ("<=", operator.le),
}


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
    foreign = sorted(
        name
        for flags in _CONTROLLER_FLAGS.values()
        for name in flags
        if name not in _CONTROLLER_FLAGS[kind] and getattr(args, name) is not None
    )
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
        model = models["plant" if flag.field.startswith("plant.") else "run"]
        _check_range(_option(name), value, flag, flag.model_field(model))
        if name == "tau_f" and plant.get("kind", "ideal") != "lag":
            raise InputError(
                f"--tau-f: only for --plant lag (got --plant {plant.get('kind', 'ideal')})"
            )
        if flag.field.startswith("plant."):
            plant = {**plant, flag.field.removeprefix("plant."): value}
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


def _flag_of(config, field: str) -> str:
    if field == "controller.sample_time_s":
        return "--pid-ts" if config.controller.kind == "pid" else "--ts"
    return _FLAG_OF_FIELD.get(field, field)


def price_run(config, force: bool) -> str | None:
    """Price ``config`` like the job API does (its default budget), before any work.

    Returns
    -------
    str or None
        A warning when the run is priced above :data:`LONG_RUN_WARNING_S` of CPU.

    Raises
    ------
    InputError
        One line naming the flag, the estimate and the limit, when the run is over the
        budget and ``force`` is not set, or has too many steps to run at all.
    """
    from .cost import DEFAULT_BUDGET, estimate_cost, first_excess

    cost = estimate_cost(config)
    if max(cost.plant_steps, cost.controller_steps) > _COUNTABLE:
        flag = _flag_of(config, "plant.step_s")
        raise InputError(
            f"{flag}: this run needs about {cost.plant_steps:.3g} plant steps and "
            f"{cost.controller_steps:.3g} controller steps, too many to run at all"
        )
    excess = first_excess(config, cost, DEFAULT_BUDGET)
    if excess is not None and not force:
        flag = _flag_of(config, excess.field)
        raise InputError(
            f"{flag}: {excess.message.partition(': ')[2]} of the job API's default "
            f"budget (--force runs it anyway)"
        )
    if cost.work_s > LONG_RUN_WARNING_S:
        return f"this run is estimated at about {cost.work_s:.0f} s of CPU"
    return None
