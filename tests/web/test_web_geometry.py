"""The mapping from simulation state to scene: colours, piston geometry, valves."""

import numpy as np
import pytest

from ddc_core.config import SystemConfig
from web.geometry import (
    PRESSURE_COLOR_STOPS,
    VALVE_CLOSED_RGB,
    VALVE_OPEN_RGB,
    CylinderLayout,
    pressure_rgb,
    valve_open,
    valve_rgb,
)

BAR = 1e5


def test_pressure_colour_ends_and_midpoint_follow_the_stops():
    rgb = pressure_rgb([20 * BAR, 100 * BAR, 180 * BAR], 20 * BAR, 180 * BAR)
    assert rgb.dtype == np.uint8 and rgb.shape == (3, 3)
    np.testing.assert_array_equal(rgb[0], PRESSURE_COLOR_STOPS[0])
    np.testing.assert_array_equal(rgb[1], PRESSURE_COLOR_STOPS[2])
    np.testing.assert_array_equal(rgb[2], PRESSURE_COLOR_STOPS[-1])


def test_pressure_colour_clips_outside_the_line_range():
    lo, hi = pressure_rgb([0.0, 400 * BAR], 20 * BAR, 180 * BAR)
    np.testing.assert_array_equal(lo, pressure_rgb(20 * BAR, 20 * BAR, 180 * BAR))
    np.testing.assert_array_equal(hi, pressure_rgb(180 * BAR, 20 * BAR, 180 * BAR))


def test_pressure_colour_brightens_monotonically():
    rgb = pressure_rgb(np.linspace(20, 180, 50) * BAR, 20 * BAR, 180 * BAR).astype(float)
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(luminance) >= -0.5)
    assert luminance[-1] - luminance[0] > 150


def test_pressure_colour_rejects_an_empty_scale():
    with pytest.raises(ValueError, match="p_max_pa"):
        pressure_rgb(1e6, 1e6, 1e6)


def test_valve_state_and_colour_follow_the_opening():
    u = np.array([[1.0, 0.0, 0.0], [0.0, 0.3, 0.7], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(valve_open(u), u > 0.5)
    rgb = valve_rgb(u)
    assert rgb.shape == (3, 3, 3)
    np.testing.assert_array_equal(rgb[0, 0], VALVE_OPEN_RGB)
    np.testing.assert_array_equal(rgb[0, 1], VALVE_CLOSED_RGB)
    # A ramping valve lies between closed and open, nearer open the more it opened.
    d_open = np.abs(rgb[1].astype(int) - VALVE_OPEN_RGB).sum(axis=1)
    assert d_open[2] < d_open[1] < d_open[0]


@pytest.mark.parametrize("x_m", [-0.2, -0.05, 0.0, 0.1, 0.25])
def test_chamber_lengths_are_l0_plus_direction_times_x(x_m):
    system = SystemConfig()
    lay = CylinderLayout.from_system(system)
    centres, lengths = lay.chamber_extents(x_m)
    expected = system.half_length_m + np.asarray(system.chamber_directions) * x_m
    np.testing.assert_allclose(lengths, expected, atol=1e-12)
    # Chambers touch the piston face on one side and their cap on the other.
    half = lay.piston_thickness_m / 2
    for c, length, d in zip(centres, lengths, system.chamber_directions, strict=False):
        if d > 0:
            assert c - length / 2 == pytest.approx(lay.left_cap_x_m)
            assert c + length / 2 == pytest.approx(x_m - half)
        else:
            assert c - length / 2 == pytest.approx(x_m + half)
            assert c + length / 2 == pytest.approx(lay.right_cap_x_m)


def test_rod_and_mass_move_with_the_piston():
    lay = CylinderLayout.from_system(SystemConfig())
    for x in (-0.1, 0.0, 0.07):
        assert lay.rod_centre_x(x) - lay.rod_centre_x(0.0) == pytest.approx(x)
        assert lay.mass_centre_x(x) - lay.mass_centre_x(0.0) == pytest.approx(x)
    springs = lay.spring_segments(0.05)
    assert springs[0, 0, 0] == pytest.approx(lay.mass_centre_x(0.05) + lay.mass_size_m / 2)
    assert springs[-1, 1, 0] == pytest.approx(lay.wall_x_m)
    np.testing.assert_allclose(springs[1:, 0], springs[:-1, 1])  # one connected zig-zag


def test_damper_stays_between_mass_and_wall_over_the_stroke():
    lay = CylinderLayout.from_system(SystemConfig())
    for x in (-lay.stroke_limit_m, 0.0, lay.stroke_limit_m):
        seg = lay.damper_segments(x)
        assert seg[:, :, 0].max() <= lay.wall_x_m + 1e-12
        assert seg[0, 0, 0] == pytest.approx(lay.mass_centre_x(x) + lay.mass_size_m / 2)


def test_exaggerated_position_is_scaled_and_clipped_to_the_stroke():
    lay = CylinderLayout.from_system(SystemConfig())
    assert lay.display_x(0.01, 5.0) == pytest.approx(0.05)
    assert lay.display_x(0.2, 5.0) == pytest.approx(lay.stroke_limit_m)
    assert lay.display_x(-0.2, 10.0) == pytest.approx(-lay.stroke_limit_m)
    assert np.all(lay.chamber_extents(lay.display_x(0.2, 10.0))[1] > 0)
    with pytest.raises(ValueError, match="exaggeration"):
        lay.display_x(0.0, 0.5)


def test_layout_follows_any_chamber_and_line_count():
    system = SystemConfig(
        chamber_areas_m2=[0.02, 0.01],
        chamber_directions=[1, -1],
        line_pressures_pa=[1e6, 5e6, 1e7, 2e7],
    )
    lay = CylinderLayout.from_system(system)
    assert lay.n_chambers == 2 and len(lay.line_y_m) == 4
    assert lay.valve_positions().shape == (2, 4, 3)
    # Lane heights are proportional to the areas and stack into the body.
    np.testing.assert_allclose(lay.lane_heights_m / lay.lane_heights_m.sum(), [2 / 3, 1 / 3])
    assert lay.lane_z_m[0] - lay.lane_heights_m[0] / 2 == pytest.approx(-lay.body_height_m / 2)
    # Each valve column sits under its chamber's cap side, inside the body's length.
    assert lay.port_x_m[0] < 0 < lay.port_x_m[1]
    assert lay.left_cap_x_m < lay.port_x_m.min() and lay.port_x_m.max() < lay.right_cap_x_m


@pytest.mark.parametrize("exaggeration", [1.0, 2.0, 5.0, 10.0])
def test_mass_clears_the_right_cap_and_the_rod_shows_over_the_whole_stroke(exaggeration):
    lay = CylinderLayout.from_system(SystemConfig())
    cap_outer = lay.right_cap_x_m + 0.02  # the cap plate the scene draws
    for x in np.linspace(-0.3, 0.3, 61):  # beyond the stroke too: clipped
        xd = lay.display_x(x, exaggeration)
        mass_left = lay.mass_centre_x(xd) - lay.mass_size_m / 2
        rod_right = lay.rod_centre_x(xd) + lay.rod_length_m / 2
        assert mass_left > cap_outer  # never drawn inside the cylinder
        assert rod_right > cap_outer  # the rod is seen between cap and mass
        assert lay.mass_centre_x(xd) + lay.mass_size_m / 2 < lay.wall_x_m
