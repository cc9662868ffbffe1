"""The Class tab's pieces that need no server: chart series, table, challenge text."""

from __future__ import annotations

import csv
import math

import numpy as np

from ddc_core.reproduce.fronts import energy_front, runs_from_history
from web.class_fronts import TUNING_HISTORY, project_fronts
from web.class_panel import FAMILIES, STARS, challenge_text, chart_data, class_table


def a_try(student, controller, e_rms, p_used, n_shift=10):
    return {
        "student": student,
        "settings": {"controller": controller, "plant": "hydraulic"},
        "e_rms_mm": e_rms,
        "e_max_mm": 2 * e_rms,
        "p_used_kw": p_used,
        "n_shift": n_shift,
    }


TRIES = [
    a_try("Ada", "PID+FSA", 1.5, 12.0, 400),
    a_try("Bo", "MPC1", 0.9, 1.3, 70),
    a_try("Cy", "MPC2", 2.0, 1.1, 60),
    a_try("Cy", "PID+FSA", 0.5, 20.0, 500),
]


def _series(x, y):
    """The (x, y) points of one chart series (its finite entries)."""
    return sorted(zip(x[np.isfinite(y)], y[np.isfinite(y)], strict=True))


def test_chart_has_one_series_per_family_and_the_papers_stars():
    x, *ys = chart_data(TRIES, {})
    assert len(ys) == 2 * len(FAMILIES) + 1
    assert all(np.isnan(y).all() for y in ys[len(FAMILIES) + 1 :])  # no fronts given
    assert np.all(np.diff(x) >= 0)  # in order of e_rms
    for family, series in zip(FAMILIES, ys, strict=False):
        mine = sorted(
            (t["e_rms_mm"], t["p_used_kw"]) for t in TRIES if t["settings"]["controller"] == family
        )
        assert _series(x, series) == mine
    assert _series(x, ys[len(FAMILIES)]) == sorted(STARS)
    # Table 3's starred PID+FSA row: W4 = 75 N/J, P_used 13.86 kW, e_mse 2.84 mm^2.
    assert (math.sqrt(2.84), 13.86) in STARS


def test_chart_carries_the_projects_fronts_from_the_committed_tuning():
    fronts = project_fronts()
    with open(TUNING_HISTORY, newline="") as f:
        rows = list(csv.DictReader(f))
    keys = {"PID+FSA": "pid", "MPC1": "mpc1", "MPC2": "mpc2"}
    x, *ys = chart_data(TRIES, fronts)
    for i, family in enumerate(FAMILIES):
        history = [
            (r["value"], r["e_mse_mm2"], r["p_used_kw"], r["n_shift"])
            for r in rows
            if r["controller"] == keys[family]
        ]
        front = energy_front(runs_from_history(history))
        assert 2 <= len(front) < len(history)  # a front, not every run
        expected = [(math.sqrt(r.e_mse_mm2), r.p_used_kw) for r in front]
        assert list(fronts[family]) == expected
        assert _series(x, ys[len(FAMILIES) + 1 + i]) == sorted(expected)
    # The tries and the stars are still there beside the fronts.
    assert _series(x, ys[len(FAMILIES)]) == sorted(STARS)
    assert np.count_nonzero(np.isfinite(np.array(ys[: len(FAMILIES)]))) == len(TRIES)


def test_table_sorts_and_projector_mode_hides_names():
    named = class_table(TRIES, "P_used", projector=False)
    rows = [line for line in named.splitlines() if line.startswith("| ")][1:]
    assert [r.split("|")[1].strip() for r in rows] == ["Cy", "Bo", "Ada", "Cy"]
    by_shifts = class_table(TRIES, "N_shift", projector=True)
    assert not any(name in by_shifts for name in ("Ada", "Bo", "Cy"))
    rows = [line for line in by_shifts.splitlines() if line.startswith("| ")][1:]
    assert [r.split("|")[-2].strip() for r in rows] == ["60", "70", "400", "500"]
    assert class_table([], "e_rms", projector=False) == "_no tries in the class yet_"


def test_challenge_text_gives_rank_and_best_value():
    assert challenge_text({"challenge": None}) == "_no challenge set_"
    challenge = {"plant": "hydraulic", "e_max_mm": 3.0, "whole_loop": True}
    status = {"challenge": challenge, "qualifying": 4, "best_p_used_kw": 1.1}
    text = challenge_text({**status, "your_rank": 2, "your_best_p_used_kw": 1.3})
    assert "hydraulic plant, e_max <= 3 mm over a whole loop" in text
    assert "4 tries meet it; best P_used 1.100 kW" in text and "your rank: 2 (1.300 kW)" in text
    assert "none of your tries" in challenge_text({**status, "your_rank": None})
