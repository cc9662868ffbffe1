"""The ``ddc calibrate`` command: targets from a CSV, ``--fit`` and ``--weight`` flags,
the fit (:func:`ddc_core.calibrate.calibrate`) printed ours against measured."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from .calibrate import CalibrationTarget, FitParameter, calibrate
from .config import SimulationConfig

__all__ = ["parse_fit", "parse_weight", "read_targets_csv", "add_calibrate_args", "run_calibrate"]


def parse_fit(text: str) -> FitParameter:
    """``PATH=LOW:HIGH`` (e.g. ``system.bulk_modulus_pa=0.4e9:1.6e9``)."""
    path, sep, bounds = text.partition("=")
    low, sep2, high = bounds.partition(":")
    try:
        low_value, high_value = float(low), float(high)
    except ValueError:
        sep = ""
    if not (sep and sep2 and path.strip()):
        raise ValueError(f"--fit: expected PATH=LOW:HIGH, got {text!r}")
    try:
        return FitParameter(path.strip(), low_value, high_value)
    except ValueError as exc:
        raise ValueError(f"--fit {exc}") from None


def parse_weight(text: str) -> tuple[str, float]:
    """``METRIC=W`` (e.g. ``e_mse_mm2=0.5``), W a number >= 0."""
    metric, sep, value = text.partition("=")
    try:
        weight = float(value)
    except ValueError:
        sep = ""
    if not (sep and metric.strip()) or not (math.isfinite(weight) and weight >= 0):
        raise ValueError(f"--weight: expected METRIC=W with W >= 0, got {text!r}")
    return metric.strip(), weight


def _cell(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text


def read_targets_csv(path: Path) -> list[CalibrationTarget]:
    """Targets from a CSV: ``target.<metric>`` columns are measured metrics, every other
    column a dotted config path overridden for that row; empty cells are left out."""
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f"--targets {path}: no rows")
    targets = []
    for number, row in enumerate(rows, start=2):
        metrics = {}
        for key, text in row.items():
            if key.startswith("target.") and text not in ("", None):
                value = _cell(text)
                if not isinstance(value, float) or not math.isfinite(value):
                    raise ValueError(
                        f"--targets {path}: line {number}, {key}: expected a number, got {text!r}"
                    )
                metrics[key.removeprefix("target.")] = value
        if not metrics:
            raise ValueError(f"--targets {path}: line {number} has no target.<metric> value")
        overrides = {
            k: _cell(v)
            for k, v in row.items()
            if not k.startswith("target.") and v not in ("", None)
        }
        targets.append(CalibrationTarget(overrides, metrics))
    return targets


def add_calibrate_args(p: argparse.ArgumentParser) -> None:
    """Register the flags of ``ddc calibrate``."""
    p.add_argument(
        "--targets",
        type=Path,
        required=True,
        help="CSV: config-path columns per run, target.<metric> columns measured",
    )
    p.add_argument(
        "--fit",
        action="append",
        required=True,
        metavar="PATH=LOW:HIGH",
        help="a config field to fit within bounds (repeat for several)",
    )
    p.add_argument(
        "--weight",
        action="append",
        default=[],
        metavar="METRIC=W",
        help="weight of a target metric in the cost (default 1; repeat for several)",
    )
    p.add_argument("--config", type=Path, help="JSON base config (default: the defaults)")
    p.add_argument(
        "--plant", choices=["ideal", "hydraulic", "lag"], help="plant of the base config"
    )
    p.add_argument(
        "--max-evals",
        type=int,
        default=30,
        help="evaluations (each runs every target once), default 30",
    )
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--out", type=Path, help="write the result as JSON here")
    p.set_defaults(func=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    """Run ``ddc calibrate``; print the fit and each target, ours against measured."""
    from .sweeps import local_executor, run_many

    try:
        if not 1 <= args.max_evals <= 1000:
            raise ValueError(f"--max-evals: must be 1..1000, got {args.max_evals}")
        if args.workers is not None and not 1 <= args.workers <= 64:
            raise ValueError(f"--workers: must be 1..64, got {args.workers}")
        parameters = [parse_fit(text) for text in args.fit]
        weights = dict(parse_weight(text) for text in args.weight)
        if not args.targets.is_file():
            raise ValueError(f"--targets: no such file {args.targets}")
        targets = read_targets_csv(args.targets)
        data = json.loads(args.config.read_text()) if args.config else {}
        if args.plant:
            data["plant"] = data.get("plant", {}) | {"kind": args.plant}
        base = SimulationConfig.model_validate(data)
        with local_executor(args.workers) as pool:
            result = calibrate(
                base,
                parameters,
                targets,
                lambda configs: run_many(configs, pool),
                args.max_evals,
                progress=lambda n, c: print(f"evaluation {n}: cost {c:.4g}", file=sys.stderr),
                weights=weights,
            )
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{result.message}; cost {result.cost_start:.4g} -> {result.cost:.4g} in "
        f"{result.evaluations} evaluations ({result.runs} runs)"
    )
    for path, value in result.values.items():
        print(f"{path}: {result.start[path]:.6g} -> {value:.6g}")
    for row in result.rows:
        cells = ", ".join(f"{k} {row['fitted'][k]:.4g} / {v:.4g}" for k, v in row["target"].items())
        print(f"{row['overrides']}: {cells} (ours / target)")
    if args.out:
        args.out.write_text(json.dumps(asdict(result), indent=1))
    return 0
