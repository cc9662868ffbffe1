"""Downloads of a session: the live window and the trial history, as CSV and JSON.

Units are in the column names (SI as the simulation keeps them, e and x also in mm).
"""

from __future__ import annotations

import csv
import io
import json

import numpy as np

from ddc_core.config import SimulationConfig

from .trials import Trial

__all__ = ["window_columns", "window_csv", "window_json", "trials_csv", "trials_json"]


def window_columns(history: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The live window's columns with their units, e(t) in mm included."""
    out = {
        "t_s": history["t_s"],
        "x_mm": history["x_m"] * 1e3,
        "x_ref_mm": history["x_ref_m"] * 1e3,
        "e_mm": (history["x_ref_m"] - history["x_m"]) * 1e3,
        "level": history["level"],
        "power_w": history["power_w"],
        "energy_j": history["energy_j"],
    }
    out.update({k: v for k, v in history.items() if k.startswith("p") and k.endswith("_pa")})
    return out


def _csv(header: list[str], rows) -> bytes:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return text.getvalue().encode()


def window_csv(history: dict[str, np.ndarray]) -> bytes:
    """The live window as CSV: one header row, one row per 20 ms sample."""
    columns = window_columns(history)
    return _csv(
        list(columns), zip(*(np.round(c, 9).tolist() for c in columns.values()), strict=True)
    )


def window_json(history: dict[str, np.ndarray], config: SimulationConfig) -> bytes:
    """The live window as JSON columns, with the settings in effect."""
    columns = window_columns(history)
    return json.dumps(
        {
            "config": config.model_dump(mode="json"),
            "columns": {k: v.tolist() for k, v in columns.items()},
        }
    ).encode()


def trials_csv(trials: list[Trial]) -> bytes:
    """The tries as CSV: settings and figures, one row each."""
    rows = [t.row() for t in trials]
    header = list(rows[0]) if rows else list(Trial.__dataclass_fields__)
    return _csv(header, ([r[k] for k in header] for r in rows))


def trials_json(trials: list[Trial]) -> bytes:
    """The tries as a JSON list of records."""
    return json.dumps([t.row() for t in trials]).encode()
