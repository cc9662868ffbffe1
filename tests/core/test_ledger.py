"""Line energies netted per line, beside the per-valve view, on every plant."""

from __future__ import annotations

import numpy as np
import pytest

from ddc_core.config import SimulationConfig, SystemConfig
from ddc_core.levels import ForceLevels
from ddc_core.plant_kernels import LEDGER_LINES
from ddc_core.plants import Plant
from ddc_core.simulation import simulate

SYSTEM = SystemConfig()
LEVELS = ForceLevels.from_system(SYSTEM)
# Levels whose three chambers sit on three different lines: no two chambers share a
# line, so no oil can pass between chambers through one.
DISTINCT = [k + 1 for k, lines in enumerate(LEVELS.lines) if len(set(lines)) == 3]


def _views(plant: Plant):
    m = plant.n_lines
    led = plant.ledger[LEDGER_LINES:]
    return led[:m], led[m : 2 * m], led[2 * m : 3 * m], led[3 * m :]


@pytest.mark.parametrize("kind", ["ideal", "lag", "hydraulic"])
def test_per_line_netting_equals_per_valve_sums_without_cross_flow(kind):
    assert len(DISTINCT) == 6
    plant = Plant(SYSTEM, kind, 1e-3, 0.02)
    plant.reset(DISTINCT[0])
    rec = np.zeros((1, 3 + plant.n_chambers + plant.n_lines))
    for level in DISTINCT[1:] + DISTINCT[::-1]:  # shifts both ways, 0.3 s each
        assert plant.advance(level, 300, rec, np.zeros(1, dtype=np.int64), 0, 10**9) >= 0
    drawn, returned, valve_drawn, valve_returned = _views(plant)
    assert drawn.sum() > 1e3 and returned.sum() > 1e3  # energy flowed both ways
    np.testing.assert_allclose(drawn, valve_drawn, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(returned, valve_returned, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("kind", ["ideal", "hydraulic"])
def test_oil_passing_between_chambers_is_not_drawn(kind):
    """A closed-loop run uses levels with two chambers on one line: netting removes
    what flows between them, per line, and leaves the net energy as it is."""
    config = SimulationConfig.model_validate(
        {"controller": {"kind": "pid", "w4": 75.0}, "plant": {"kind": kind}, "duration_s": 8.0}
    )
    energy = simulate(config).metrics.energy
    drawn, returned = np.array(energy.line_drawn_kj), np.array(energy.line_returned_kj)
    valve_drawn = np.array(energy.valve_line_drawn_kj)
    valve_returned = np.array(energy.valve_line_returned_kj)
    assert np.all(drawn <= valve_drawn + 1e-9) and np.all(returned <= valve_returned + 1e-9)
    assert drawn.sum() < 0.99 * valve_drawn.sum()  # some oil did pass between chambers
    np.testing.assert_allclose(drawn - returned, valve_drawn - valve_returned, atol=1e-6)
    assert energy.drawn_kj == pytest.approx(drawn.sum())
