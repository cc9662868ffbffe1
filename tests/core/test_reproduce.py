"""End-to-end check of ``ddc reproduce --quick`` and of the claims logic."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest

from ddc_core.reproduce.claims import judge_claims


def _rows(values, mse, power, e_max=None):
    e_max = e_max or [1.0] * len(values)
    return [
        {"value": v, "e_mse_mm2": e, "p_used_kw": p, "e_max_mm": m, "status": "completed"}
        for v, e, p, m in zip(values, mse, power, e_max, strict=True)
    ]


def _tuned(mpc_power, mpc_shifts, errors=(3.0, 3.0, 3.0)):
    return {
        "mpc1": {"p_used_kw": mpc_power, "n_shift": mpc_shifts, "e_mse_mm2": errors[0]},
        "mpc2": {"p_used_kw": mpc_power, "n_shift": mpc_shifts, "e_mse_mm2": errors[1]},
        "pid": {"p_used_kw": 10.0, "n_shift": 400, "e_mse_mm2": errors[2]},
    }


GOOD = {
    "fig6a": _rows([0.1, 0.2, 0.3, 0.5, 1.0, 2.0], [5, 3, 2, 1, 0.95, 0.97], [1] * 6),
    "fig6b": _rows([0.05, 0.1, 0.2, 0.3], [1, 2, 3, 4], [4, 3, 2, 1]),
    "fig7a": _rows([0, 1e-5, 1e-4, 2e-4], [1, 2, 3, 4], [4, 3, 2, 1]),
    "fig7b": _rows([1, 3, 10, 12], [1, 2, 3, 4], [4, 3, 2, 1]),
    "fig8": _rows([0, 75, 300, 400], [1, 2, 3, 4], [4, 3, 2, 1]),
}


def test_claims_follow_the_data_both_ways():
    assert all(c.reproduced for c in judge_claims(GOOD, _tuned(1.0, 50), 3.0))
    bad = {
        k: _rows([r["value"] for r in v], [r["p_used_kw"] for r in v], [r["e_mse_mm2"] for r in v])
        for k, v in GOOD.items()
    }
    bad["fig6a"] = _rows([0.1, 0.5, 2.0], [5, 4, 1], [1, 1, 1])  # still improving past 0.5 s
    verdicts = [c.reproduced for c in judge_claims(bad, _tuned(5.0, 300), 3.0)]
    assert verdicts == [False] * 6


def test_fig8_like_series_is_not_reproduced():
    """The committed fig8 data: energy falls only because of the last point, where the
    PID no longer tracks (e_max 34.7 mm); without it the rank trend is -0.39."""
    w4 = [0, 25, 50, 75, 100, 180, 300, 500]
    power = [10.48, 5.47, 3.72, 3.89, 4.97, 4.80, 4.83, 3.24]
    mse = [1.70, 1.54, 1.63, 1.78, 2.21, 3.00, 4.34, 106.2]
    e_max = [3.4, 3.6, 4.3, 4.3, 4.4, 5.1, 6.1, 34.7]
    claim5 = judge_claims(GOOD | {"fig8": _rows(w4, mse, power, e_max)}, _tuned(1.0, 50), 3.0)[4]
    assert not claim5.reproduced
    assert "W4 = 500" in claim5.evidence and "-0.39" in claim5.evidence
    # The same series with the collapsed point still tracking would pass on the full
    # Spearman alone (-0.60) but not with one point left out.
    full = judge_claims(GOOD | {"fig8": _rows(w4, mse, power)}, _tuned(1.0, 50), 3.0)[4]
    assert not full.reproduced


def test_one_outlier_cannot_make_a_trend():
    # Flat energy except one low last point: Spearman over all is negative, but not
    # robust to leaving that point out.
    claim = judge_claims(
        GOOD
        | {
            "fig7b": _rows([1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6], [2.0, 2.1, 1.9, 2.05, 1.95, 0.5])
        },
        _tuned(1.0, 50),
        3.0,
    )[3]
    assert not claim.reproduced


@pytest.mark.parametrize(
    "errors, ok",
    [
        ((3.0, 2.8, 2.6), True),  # below the target counts: the least energy with e_mse <= 3
        ((1.24, 2.11, 1.70), True),
        ((3.0, 3.0, 3.2), False),
        ((3.4, 3.0, 3.0), False),
    ],
)
def test_claim6_needs_every_family_at_most_at_the_target(errors, ok):
    claim6 = judge_claims(GOOD, _tuned(1.0, 50, errors), 3.0)[5]
    assert claim6.reproduced is ok
    if not ok:
        assert "no run with e_mse <= 3 mm^2" in claim6.evidence


def test_quick_verdicts_are_marked_indicative():
    assert all(c.indicative for c in judge_claims(GOOD, _tuned(1.0, 50), 3.0, indicative=True))


@pytest.mark.slow
def test_quick_reproduction_end_to_end(tmp_path):
    out = tmp_path / "repro"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "ddc_cli",
            "reproduce",
            "--quick",
            "--out",
            str(out),
            "--workers",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    # The progress shows at once, before the first run has finished.
    lines = [line for line in proc.stderr.splitlines() if line.startswith("reproduce:")]
    assert lines[0] == "reproduce:   0.0% in 0 s", proc.stderr
    report = (out / "report.md").read_text()
    assert "**Smoke test**" in report and "indicative only" in report
    for name in ("fig3.png", "fig4.png", "fig6.png", "fig7.png", "fig8.png", "pareto.png"):
        png = (out / name).read_bytes()
        assert png.startswith(b"\x89PNG") and len(png) > 10_000, name
        assert name in report
    results = json.loads((out / "data" / "results.json").read_text())
    for key in ("fig6a", "fig6b", "fig7a", "fig7b", "fig8"):
        with open(out / "data" / f"{key}.csv") as handle:
            rows = list(csv.DictReader(handle))
        assert len(rows) >= 3
        for row in rows:
            assert math.isfinite(float(row["e_mse_mm2"])) and float(row["e_mse_mm2"]) >= 0
            assert math.isfinite(float(row["p_used_kw"]))
    assert len(results["table3"]) == len(results["table3_calibrated"]) == 9
    assert all(c["indicative"] for c in results["claims"])
    # The tuned value is the least-energy run meeting the target among every run the
    # tuner made (recomputed here from the history CSV).
    with open(out / "data" / "tuning_history.csv") as handle:
        history = list(csv.DictReader(handle))
    for kind, row in results["tuned"].items():
        feasible = [
            h
            for h in history
            if h["controller"] == kind and float(h["e_mse_mm2"]) <= results["target_e_mse_mm2"]
        ]
        if feasible:
            best = min(feasible, key=lambda h: float(h["p_used_kw"]))
            assert float(best["value"]) == pytest.approx(row["value"])
    # The DE ladder scored every rung on problems the exact solver also solved.
    with open(out / "data" / "de_ladder.csv") as handle:
        rungs = list(csv.DictReader(handle))
    assert {r["controller"] for r in rungs} == {"mpc1", "mpc2"}
    assert all(r["exact_never_worse"] == "True" for r in rungs)
    assert f"{results['elapsed_s']:.1f} s" in report
