"""The project's energy-against-error fronts: the Class chart's reference lines.

Each controller family's front (:func:`ddc_core.reproduce.fronts.energy_front`: the runs
no other run of the family beats in both energy and error) over every run the committed
reproduction's tuner made (``docs/report/data/tuning_history.csv``, written by ``ddc
reproduce``): the hydraulic plant with the default model (assumed volumes, bulk modulus
and valve, not the calibrated ones) on the default trajectory. Points are (e_rms mm,
P_used kW), e_rms being the root of the file's mean squared error.
"""

from __future__ import annotations

import csv
import math
from functools import cache
from pathlib import Path

from ddc_core.reproduce.fronts import Run, energy_front

__all__ = ["FRONTS_CAPTION", "TUNING_HISTORY", "project_fronts"]

TUNING_HISTORY = Path(__file__).resolve().parents[1] / "docs/report/data/tuning_history.csv"
FRONTS_CAPTION = "lines: the project's fronts, hydraulic plant, default model"
_FAMILY = {"pid": "PID+FSA", "mpc1": "MPC1", "mpc2": "MPC2"}


@cache
def project_fronts(path: Path = TUNING_HISTORY) -> dict[str, tuple[tuple[float, float], ...]]:
    """Each family's front as (e_rms mm, P_used kW) by ascending error.

    Empty where ``path`` is absent (an installed wheel carries no docs/).
    """
    if not path.is_file():
        return {}
    runs: dict[str, list[Run]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            run = Run(
                float(row["value"]),
                float(row["e_mse_mm2"]),
                float(row["p_used_kw"]),
                int(row["n_shift"]),
            )
            runs.setdefault(_FAMILY[row["controller"]], []).append(run)
    return {
        family: tuple((math.sqrt(r.e_mse_mm2), r.p_used_kw) for r in energy_front(family_runs))
        for family, family_runs in runs.items()
    }
