"""Force levels and shift losses against the paper's Fig. 2 and hand calculations."""

import itertools

import numpy as np
import pytest

from ddc_core.config import SystemConfig
from ddc_core.levels import ForceLevels, chamber_volumes

BAR = 1e5


def test_paper_levels_span_fig2_range_in_ascending_order():
    levels = ForceLevels.from_system(SystemConfig())
    assert levels.count == 27
    assert np.all(np.diff(levels.forces_n) > 0)
    # Fig. 2: from -329.2 kN (A1 on 20 bar, A2 and A3 on 180 bar) to +381.2 kN.
    assert levels.force(1) == pytest.approx(-329.2e3, abs=1.0)
    assert levels.force(27) == pytest.approx(381.2e3, abs=1.0)
    np.testing.assert_array_equal(levels.lines[0], [0, 2, 2])
    np.testing.assert_array_equal(levels.lines[-1], [2, 0, 0])


def test_every_level_force_is_its_pressures_times_signed_areas():
    levels = ForceLevels.from_system(SystemConfig())
    area = np.array([235e-4, 122e-4, 87e-4])
    line_bar = np.array([20.0, 100.0, 180.0])
    for lines, force in zip(levels.lines, levels.forces_n, strict=False):
        p = line_bar[lines] * BAR
        assert force == pytest.approx(area[0] * p[0] - area[1] * p[1] - area[2] * p[2], abs=1e-6)
    # All 27 combinations appear exactly once.
    assert len({tuple(row) for row in levels.lines}) == 27


def test_steady_positions_are_force_over_stiffness():
    system = SystemConfig()
    levels = ForceLevels.from_system(system)
    x = levels.steady_positions_m()
    np.testing.assert_allclose(x, levels.forces_n / 2513e3, rtol=1e-15)
    assert x[0] == pytest.approx(-0.1310, abs=1e-4)
    assert x[-1] == pytest.approx(0.1517, abs=1e-4)
    # Every rest position lies inside the default stroke.
    assert np.all(np.abs(x) < system.stroke_limit_m)


def test_nearest_zero_level_has_least_absolute_force():
    levels = ForceLevels.from_system(SystemConfig())
    k = levels.nearest_zero_level()
    assert abs(levels.force(k)) == np.min(np.abs(levels.forces_n))


def test_four_chambers_on_two_lines_give_sixteen_sorted_levels():
    system = SystemConfig(
        chamber_areas_m2=[0.02, 0.01, 0.005, 0.0025],
        chamber_directions=[1, -1, 1, -1],
        line_pressures_pa=[10 * BAR, 200 * BAR],
    )
    levels = ForceLevels.from_system(system)
    assert system.level_count == levels.count == 16
    signed = np.array([0.02, -0.01, 0.005, -0.0025])
    brute = sorted(
        float(np.dot(signed, np.array(c) * BAR)) for c in itertools.product([10.0, 200.0], repeat=4)
    )
    np.testing.assert_allclose(levels.forces_n, brute, rtol=1e-12)
    np.testing.assert_allclose(levels.steady_positions_m(), levels.forces_n / 2513e3)
    np.testing.assert_allclose(levels.pressures_pa @ signed, levels.forces_n, rtol=1e-12)


def test_chamber_volumes_follow_the_piston():
    system = SystemConfig()
    v0 = chamber_volumes(system, 0.0)
    np.testing.assert_allclose(v0, 2e-3 + np.array([235e-4, 122e-4, 87e-4]) * 0.30)
    v = chamber_volumes(system, 0.1)
    np.testing.assert_allclose(v - v0, np.array([235e-4, -122e-4, -87e-4]) * 0.1)


def test_shift_loss_table_is_half_dp_squared_volume_over_beta():
    system = SystemConfig()
    levels = ForceLevels.from_system(system)
    table = levels.shift_loss_table(0.0)
    assert table.shape == (27, 27)
    np.testing.assert_array_equal(np.diag(table), 0.0)
    np.testing.assert_allclose(table, table.T)
    # Level 1 -> 27 swaps every chamber between 20 and 180 bar.
    volumes = chamber_volumes(system, 0.0)
    expected = 0.5 * (160 * BAR) ** 2 * volumes.sum() / 1e9
    assert table[0, 26] == pytest.approx(expected, rel=1e-12)
    # The model docs: a full 160 bar shift of chamber 1 alone costs about 1.2 kJ.
    assert 0.5 * (160 * BAR) ** 2 * volumes[0] / 1e9 == pytest.approx(1.16e3, rel=0.01)


def test_throttle_coefficient_matches_eq17():
    levels = ForceLevels.from_system(SystemConfig())
    areas = np.array([235e-4, 122e-4, 87e-4])
    assert levels.throttle_coefficient() == pytest.approx(np.sum(areas**3) / 3.536e-6**2)
