"""End-to-end check of ``ddc reproduce --quick`` and of the claims logic."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest

from ddc_core.reproduce import judge_claims


def _rows(values, mse, power):
    return [{"value": v, "e_mse_mm2": e, "p_used_kw": p} for v, e, p in zip(values, mse, power, strict=False)]


def _tuned(mpc_power, mpc_shifts):
    return {"mpc1": {"p_used_kw": mpc_power, "n_shift": mpc_shifts, "e_mse_mm2": 3.0},
            "mpc2": {"p_used_kw": mpc_power, "n_shift": mpc_shifts, "e_mse_mm2": 3.0},
            "pid": {"p_used_kw": 10.0, "n_shift": 400, "e_mse_mm2": 3.0}}


def test_claims_follow_the_data_both_ways():
    good = {
        "fig6a": _rows([0.1, 0.3, 0.5, 1.0, 2.0], [5, 2, 1, 0.95, 0.97], [1, 1, 1, 1, 1]),
        "fig6b": _rows([0.05, 0.1, 0.2], [1, 2, 3], [3, 2, 1]),
        "fig7a": _rows([0, 1e-5, 1e-4], [1, 2, 3], [3, 2, 1]),
        "fig7b": _rows([1, 3, 10], [1, 2, 3], [3, 2, 1]),
        "fig8": _rows([0, 75, 300], [1, 2, 3], [3, 2, 1]),
    }
    assert all(c.reproduced for c in judge_claims(good, _tuned(1.0, 50)))
    bad = {k: _rows([r["value"] for r in v], [r["p_used_kw"] for r in v],
                    [r["e_mse_mm2"] for r in v]) for k, v in good.items()}
    bad["fig6a"] = _rows([0.1, 0.5, 2.0], [5, 4, 1], [1, 1, 1])  # still improving past 0.5 s
    verdicts = [c.reproduced for c in judge_claims(bad, _tuned(5.0, 300))]
    assert verdicts == [False] * 6


@pytest.mark.slow
def test_quick_reproduction_end_to_end(tmp_path):
    out = tmp_path / "repro"
    proc = subprocess.run([sys.executable, "-m", "ddc_cli", "reproduce", "--quick",
                           "--out", str(out), "--workers", "2"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    for name in ("fig6.png", "fig7.png", "fig8.png", "pareto.png"):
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
    assert len(results["table3"]) == 9
    assert set(results["tuned"]) == {"mpc1", "mpc2", "pid"}
    # The claims block in the report is the one computed from the stored data.
    recomputed = judge_claims(results["studies"], results["tuned"])
    assert [c.reproduced for c in recomputed] == [c["reproduced"] for c in results["claims"]]
    for claim in recomputed:
        assert claim.evidence in report
    assert f"{results['elapsed_s']:.1f} s" in report
