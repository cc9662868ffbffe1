"""Downloads of a session: the live window and the trial history, as CSV and JSON.

In the units the page shows (mm, bar, kW, kJ), named in the column headers; the window
export carries the settings in effect (CSV: ``#`` lines before the header, JSON: its
``config`` and ``settings``). A try's row has only its own controller's tuning.
"""

from __future__ import annotations

import csv
import io
import json

import numpy as np

from ddc_core.config import SimulationConfig
from ddc_core.units import BAR_PA, J_PER_KJ, MM_PER_M, W_PER_KW

from .controls import TUNING_FIELDS
from .trials import Trial

__all__ = [
    "window_columns",
    "window_csv",
    "window_json",
    "trials_csv",
    "trials_json",
    "last_loop",
    "recent",
]


def recent(history: dict[str, np.ndarray], seconds: float) -> dict[str, np.ndarray]:
    """The samples of the last ``seconds`` of ``history``."""
    t = history["t_s"]
    keep = t >= (t[-1] - seconds - 1e-9) if t.size else np.zeros(0, dtype=bool)
    return {k: v[keep] for k, v in history.items()}


def last_loop(
    history: dict[str, np.ndarray], t0_s: float, period_s: float
) -> dict[str, np.ndarray] | None:
    """The samples of the last whole loop of the trajectory in ``history`` (loops start
    at ``t0_s + k * period_s``), None when the window holds no whole loop."""
    t = history["t_s"]
    if t.size < 2:
        return None
    end = t0_s + period_s * np.floor((t[-1] - t0_s) / period_s + 1e-9)
    start = end - period_s
    if start < t0_s - 1e-9 or t[0] > start + 0.5 * (t[1] - t[0]):
        return None
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    return {k: v[keep] for k, v in history.items()}


def window_columns(history: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The live window's columns in the page's units, named with them."""
    out = {
        "t_s": history["t_s"],
        "x_mm": history["x_m"] * MM_PER_M,
        "x_ref_mm": history["x_ref_m"] * MM_PER_M,
        "e_mm": (history["x_ref_m"] - history["x_m"]) * MM_PER_M,
        "level": history["level"],
        "power_kw": history["power_w"] / W_PER_KW,
        "energy_kj": history["energy_j"] / J_PER_KJ,
    }
    chambers = sorted(k for k in history if k.startswith("p") and k.endswith("_pa"))
    out.update({f"{k[:-3]}_bar": history[k] / BAR_PA for k in chambers})
    return out


def settings_lines(config: SimulationConfig, trajectory: str = "") -> list[str]:
    """The settings in effect, one ``name: value`` line each (page units);
    ``trajectory``: the name of its preset."""
    c = config.controller
    lines = [f"controller: {c.kind}"]
    if c.kind == "pid":
        lines.append(f"w4_n_per_j: {c.w4:g}")
    else:
        lines += [f"sample_time_s: {c.sample_time_s:g}", f"horizon_s: {c.horizon_s:g}"]
        if c.kind == "mpc1":
            lines.append(f"w1_per_j: {c.w1:g}")
        else:
            lines.append(f"delta_mm: {c.delta_m * MM_PER_M:g}")
    lines.append(f"plant: {config.plant.kind}")
    if trajectory:
        lines.append(f"trajectory: {trajectory}")
    return lines


def _csv(header: list[str], rows) -> bytes:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return text.getvalue().encode()


def window_csv(
    history: dict[str, np.ndarray], config: SimulationConfig, trajectory: str = ""
) -> bytes:
    """The live window as CSV: ``# name: value`` lines with the settings in effect,
    one header row, one row per 20 ms sample."""
    columns = window_columns(history)
    lines = settings_lines(config, trajectory)
    comments = "".join(f"# {line}\n" for line in lines).encode()
    return comments + _csv(
        list(columns), zip(*(np.round(c, 6).tolist() for c in columns.values()), strict=True)
    )


def window_json(
    history: dict[str, np.ndarray], config: SimulationConfig, trajectory: str = ""
) -> bytes:
    """The live window as JSON columns, with the settings in effect."""
    columns = window_columns(history)
    lines = settings_lines(config, trajectory)
    return json.dumps(
        {
            "settings": dict(line.split(": ", 1) for line in lines),
            "config": config.model_dump(mode="json"),
            "columns": {k: np.round(v, 6).tolist() for k, v in columns.items()},
        }
    ).encode()


def _trial_row(trial: Trial) -> dict:
    """A try as one record: its controller, that controller's tuning, its figures."""
    row = trial.row()
    own = set(TUNING_FIELDS[trial.values.controller])
    tuning = {"w1", "w4", "delta_mm", "sample_time_s", "horizon_s"}
    return {
        k: (round(v, 6) if isinstance(v, float) else v)
        for k, v in row.items()
        if k not in tuning or k in own
    }


def trials_csv(trials: list[Trial]) -> bytes:
    """The tries as CSV: settings and figures, one row each (blank: a tuning field the
    try's controller does not have)."""
    rows = [_trial_row(t) for t in trials]
    header = list(trials[0].row()) if trials else list(Trial.__dataclass_fields__)
    return _csv(header, ([r.get(k, "") for k in header] for r in rows))


def trials_json(trials: list[Trial]) -> bytes:
    """The tries as a JSON list of records."""
    return json.dumps([_trial_row(t) for t in trials]).encode()
