"""Claim 6 on the fronts: front extraction and the three readings on small synthetic data."""

from __future__ import annotations

import pytest

from ddc_core.reproduce.claims import judge_claims
from ddc_core.reproduce.fronts import (
    Run,
    energy_at_error,
    energy_front,
    least_in_band,
    least_within,
    neighbour_energies,
    read_front,
    runs_from_history,
)

# A PID-like family whose energy is not monotone in its parameter: the band's run
# (w = 125, 2.97 mm^2) is beaten in both energy and error by w = 150.
PID = runs_from_history(
    [
        (0.0, 1.70, 10.5, 660),
        (50.0, 1.63, 3.72, 520),
        (100.0, 2.21, 4.97, 580),
        (125.0, 2.97, 5.13, 600),
        (150.0, 2.35, 3.61, 560),
        (175.0, 2.45, 4.47, 570),
        (200.0, 3.09, 4.84, 590),
        (300.0, 4.34, 4.83, 590),
    ]
)


def test_front_keeps_only_non_dominated_runs():
    front = energy_front(PID)
    assert [r.value for r in front] == [50.0, 150.0]  # by ascending error
    for run in PID:
        if run not in front:
            assert any(f.p_used_kw <= run.p_used_kw and f.e_mse_mm2 <= run.e_mse_mm2 for f in front)


def test_three_readings_differ_where_energy_is_not_monotone():
    assert least_within(PID, 3.0).value == 150.0  # the headline, a front run
    assert least_in_band(PID, 3.0, 0.1).value == 125.0  # 2.7..3.0 only
    # Crossings of 3 mm^2 in parameter order: 100-125 (no: both below), 125-150
    # (2.97 -> 2.35, no), 175-200: 4.47 + (3 - 2.45) / 0.64 * 0.37 = 4.788 kW.
    assert energy_at_error(PID, 3.0) == pytest.approx(4.47 + 0.55 / 0.64 * 0.37)
    assert least_within(PID, 1.0) is None and least_in_band(PID, 1.0, 0.1) is None
    assert energy_at_error(PID, 10.0) is None


def test_neighbours_are_next_in_parameter():
    run = least_within(PID, 3.0)
    assert [r.value for r in neighbour_energies(PID, run)] == [100.0, 125.0, 150.0, 175.0, 200.0]
    assert [r.value for r in neighbour_energies(PID, PID[0])] == [0.0, 50.0, 100.0]


def test_read_front_bundles_the_readings():
    reading = read_front(PID, 3.0, 0.1)
    assert reading.within == Run(150.0, 2.35, 3.61, 560)
    assert reading.band.value == 125.0 and len(reading.neighbours) == 5
    assert reading.at_target_kw == pytest.approx(energy_at_error(PID, 3.0))


def _family(scale: float, shifts: int):
    return [
        (v, e, p * scale, shifts)
        for v, e, p, _ in ((r.value, r.e_mse_mm2, r.p_used_kw, 0) for r in PID)
    ]


def test_claim6_uses_the_front_reading_and_shows_the_others():
    rows = {
        k: {"history": h, "e_mse_mm2": 0.0, "p_used_kw": 0.0, "n_shift": 0}
        for k, h in (
            ("mpc1", _family(0.1, 56)),
            ("mpc2", _family(0.125, 56)),
            ("pid", [(r.value, r.e_mse_mm2, r.p_used_kw, r.n_shift) for r in PID]),
        )
    }
    flat = [{"value": v, "e_mse_mm2": v, "p_used_kw": 5 - v, "e_max_mm": 1.0} for v in (1, 2, 3, 4)]
    studies = {k: flat for k in ("fig6a", "fig6b", "fig7a", "fig7b", "fig8")}
    claim = judge_claims(studies, rows, 3.0)[5]
    # Same shapes, so each MPC's headline is its w = 150 run: 10x and 8x, 10x fewer shifts.
    assert claim.reproduced
    assert "MPC1: 10.0x less energy, 10.0x fewer shifts" in claim.evidence
    assert "MPC2: 8.0x less energy" in claim.evidence
    assert "band 2.7..3 mm^2: MPC1 10.0x" in claim.evidence
    assert "3.61..5.13 kW (+0 %..+42 % of it)" in claim.evidence
    # The same families with PID only 2.5x dearer at its headline: not several times.
    rows["pid"]["history"] = [(v, e, p / 4, n) for v, e, p, n in rows["pid"]["history"]]
    assert not judge_claims(studies, rows, 3.0)[5].reproduced
