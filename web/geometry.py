"""The mapping from simulation state to scene: colours, piston geometry and valve states.

Pure functions and one frozen layout object, with no viser import, so that they are
unit-tested on their own. The scene is a schematic of the DDC drawn from its
:class:`~ddc_core.config.SystemConfig`, for any number of chambers and lines:

* the cylinder lies along the world x axis; chamber ``i`` is a lane of height
  proportional to its area, stacked in z, the lanes together forming the body;
* a chamber pushing +x (direction +1) spans the left cap to the piston, one pushing -x
  spans the piston to the right cap, so that its drawn length is ``L0 + d x`` as in its
  volume ``V = Vd + A (L0 + d x)``;
* the rod leaves through the right cap to the load mass; spring and damper tie the mass
  to a wall;
* the supply lines run along x below the cylinder, one per line pressure, at depths y;
  each chamber has one valve on every line, in a column below the chamber's cap.

All lengths are metres in the scene frame. The drawn position may be exaggerated by a
factor; it is then clipped to the stroke so that no chamber is drawn with a negative
length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddc_core.config import SystemConfig

__all__ = [
    "PRESSURE_COLOR_STOPS",
    "VALVE_OPEN_RGB",
    "VALVE_CLOSED_RGB",
    "pressure_rgb",
    "pressure_scale_ticks_pa",
    "framed_camera",
    "valve_rgb",
    "valve_open",
    "CylinderLayout",
]

# Viridis sampled at 0, 0.25, 0.5, 0.75, 1: perceptually ordered, readable for the
# colour-blind, dark for low and bright for high pressure.
PRESSURE_COLOR_STOPS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float
)
VALVE_OPEN_RGB = (40, 200, 80)
VALVE_CLOSED_RGB = (90, 90, 90)
VALVE_OPEN_THRESHOLD = 0.5


def pressure_rgb(pressure_pa, p_min_pa: float, p_max_pa: float) -> np.ndarray:
    """Colour of ``pressure_pa`` on the [p_min, p_max] scale, clipped at its ends.

    Parameters
    ----------
    pressure_pa : float or array_like
        Chamber pressure(s) in Pa.
    p_min_pa, p_max_pa : float
        Ends of the scale (the lowest and highest line pressure).

    Returns
    -------
    ndarray of uint8, shape (..., 3)
        RGB, interpolated linearly between :data:`PRESSURE_COLOR_STOPS`.
    """
    if not p_max_pa > p_min_pa:
        raise ValueError(f"p_max_pa: must exceed p_min_pa ({p_min_pa}), got {p_max_pa}")
    p = np.asarray(pressure_pa, dtype=float)
    frac = np.clip((p - p_min_pa) / (p_max_pa - p_min_pa), 0.0, 1.0)
    knots = np.linspace(0.0, 1.0, len(PRESSURE_COLOR_STOPS))
    rgb = np.stack([np.interp(frac, knots, PRESSURE_COLOR_STOPS[:, c]) for c in range(3)], axis=-1)
    return np.rint(rgb).astype(np.uint8)


def pressure_scale_ticks_pa(line_pressures_pa) -> np.ndarray:
    """The labelled ticks of the pressure scale: the line pressures themselves."""
    return np.asarray(line_pressures_pa, dtype=float)


def valve_open(u: np.ndarray) -> np.ndarray:
    """Which valves count as open: opening above one half (u is 0..1 with a ramp)."""
    return np.asarray(u) > VALVE_OPEN_THRESHOLD


def valve_rgb(u: np.ndarray) -> np.ndarray:
    """Valve colours, shape (n_chambers, n_lines, 3): green open, grey closed, blended
    by the opening while a valve ramps."""
    opening = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)[..., None]
    rgb = (1 - opening) * np.asarray(VALVE_CLOSED_RGB) + opening * np.asarray(VALVE_OPEN_RGB)
    return np.rint(rgb).astype(np.uint8)


@dataclass(frozen=True)
class CylinderLayout:
    """Where every part of the DDC schematic sits, from a :class:`SystemConfig`.

    Attributes
    ----------
    half_length_m : float
        L0: chamber length at x = 0.
    stroke_limit_m : float
        The drawn position is clipped to +-this.
    piston_thickness_m, depth_m : float
        Piston plate thickness (x) and lane depth (y).
    lane_heights_m, lane_z_m : ndarray, shape (n_chambers,)
        Height (proportional to area) and centre height of each chamber lane.
    directions : ndarray, shape (n_chambers,)
        +1 where the chamber pushes +x, -1 where it pushes -x.
    port_x_m : ndarray, shape (n_chambers,)
        x of each chamber's valve column.
    line_y_m : ndarray, shape (n_lines,)
        Depth of each supply line; the lines run at height ``manifold_z_m``.
    """

    half_length_m: float
    stroke_limit_m: float
    piston_thickness_m: float
    depth_m: float
    lane_heights_m: np.ndarray
    lane_z_m: np.ndarray
    directions: np.ndarray
    port_x_m: np.ndarray
    line_y_m: np.ndarray
    manifold_z_m: float
    rod_length_m: float
    rod_radius_m: float
    mass_size_m: float
    wall_x_m: float

    @classmethod
    def from_system(cls, system: SystemConfig) -> CylinderLayout:
        """Lay out the schematic of ``system``'s chambers and lines."""
        areas = np.asarray(system.chamber_areas_m2, dtype=float)
        directions = np.asarray(system.chamber_directions, dtype=float)
        depth = float(np.sqrt(areas.sum()))
        heights = areas / depth
        tops = np.cumsum(heights)
        lane_z = tops - heights / 2 - tops[-1] / 2
        l0 = system.half_length_m
        thickness = 0.1 * l0
        left_cap = -l0 - thickness / 2
        right_cap = l0 + thickness / 2
        spacing = 0.25 * l0
        port_x = np.zeros(len(areas))
        left = np.flatnonzero(directions > 0)
        right = np.flatnonzero(directions < 0)
        port_x[left] = left_cap + spacing * (0.5 + np.arange(len(left)))
        port_x[right] = right_cap - spacing * (0.5 + np.arange(len(right)))[::-1]
        n_lines = len(system.line_pressures_pa)
        line_y = (np.arange(n_lines) - (n_lines - 1) / 2) * 0.6 * depth
        manifold_z = -tops[-1] / 2 - 0.6 * l0
        # Long enough that at the far -x end of the stroke the rod still leaves the right
        # cap and the mass clears the cap (plate of 0.02 m outside its inner face).
        rod_length = l0 + system.stroke_limit_m + 2 * thickness + 0.02
        mass = 0.8 * depth
        return cls(
            half_length_m=l0,
            stroke_limit_m=system.stroke_limit_m,
            piston_thickness_m=thickness,
            depth_m=depth,
            lane_heights_m=heights,
            lane_z_m=lane_z,
            directions=directions,
            port_x_m=port_x,
            line_y_m=line_y,
            manifold_z_m=float(manifold_z),
            rod_length_m=rod_length,
            rod_radius_m=0.12 * depth,
            mass_size_m=mass,
            wall_x_m=right_cap + rod_length + mass + max(1.2 * l0, 1.5 * system.stroke_limit_m),
        )

    @property
    def n_chambers(self) -> int:
        """Number of chambers."""
        return len(self.directions)

    @property
    def left_cap_x_m(self) -> float:
        """Inner face of the left end cap."""
        return -self.half_length_m - self.piston_thickness_m / 2

    @property
    def right_cap_x_m(self) -> float:
        """Inner face of the right end cap."""
        return self.half_length_m + self.piston_thickness_m / 2

    @property
    def body_height_m(self) -> float:
        """Total height of the stacked lanes."""
        return float(self.lane_heights_m.sum())

    def display_x(self, x_m: float, exaggeration: float = 1.0) -> float:
        """Drawn piston position: ``x`` times ``exaggeration``, clipped to the stroke."""
        if not exaggeration >= 1.0:
            raise ValueError(f"exaggeration: must be >= 1, got {exaggeration}")
        limit = self.stroke_limit_m
        return float(np.clip(x_m * exaggeration, -limit, limit))

    def chamber_extents(self, x_display_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Centre x and length of each chamber's drawn volume at piston position ``x``.

        Returns
        -------
        centres_x_m, lengths_m : ndarray, shape (n_chambers,)
            Lengths are ``L0 + d x``.
        """
        half = self.piston_thickness_m / 2
        face = np.where(self.directions > 0, x_display_m - half, x_display_m + half)
        cap = np.where(self.directions > 0, self.left_cap_x_m, self.right_cap_x_m)
        return (face + cap) / 2, np.abs(face - cap)

    def rod_centre_x(self, x_display_m: float) -> float:
        """Centre of the rod, from the piston's right face on."""
        return x_display_m + self.piston_thickness_m / 2 + self.rod_length_m / 2

    def mass_centre_x(self, x_display_m: float) -> float:
        """Centre of the load mass, at the rod's end."""
        return x_display_m + self.piston_thickness_m / 2 + self.rod_length_m + self.mass_size_m / 2

    def valve_positions(self) -> np.ndarray:
        """Centre of valve (chamber i, line j), shape (n_chambers, n_lines, 3)."""
        n, m = self.n_chambers, len(self.line_y_m)
        pos = np.zeros((n, m, 3))
        pos[:, :, 0] = self.port_x_m[:, None]
        pos[:, :, 1] = self.line_y_m[None, :]
        pos[:, :, 2] = self.manifold_z_m + 0.25 * self.half_length_m
        return pos

    def spring_segments(self, x_display_m: float, coils: int = 8) -> np.ndarray:
        """Zig-zag spring from the mass to the wall, as (N, 2, 3) line segments."""
        start = self.mass_centre_x(x_display_m) + self.mass_size_m / 2
        xs = np.linspace(start, self.wall_x_m, 2 * coils + 1)
        zs = np.zeros_like(xs)
        zs[1:-1:2] = 0.12 * self.mass_size_m
        zs[2:-1:2] = -0.12 * self.mass_size_m
        zs += 0.25 * self.mass_size_m
        points = np.stack([xs, np.zeros_like(xs), zs], axis=-1)
        return np.stack([points[:-1], points[1:]], axis=1)

    @property
    def wall_gap_m(self) -> float:
        """Distance from the load mass to the wall at x = 0."""
        return self.wall_x_m - self.mass_centre_x(0.0) - self.mass_size_m / 2

    def damper_segments(self, x_display_m: float) -> np.ndarray:
        """Dashpot from the mass to the wall: rod, piston disc and open cup, (N, 2, 3)."""
        start = self.mass_centre_x(x_display_m) + self.mass_size_m / 2
        gap = self.wall_gap_m
        tip = min(start + 0.5 * (gap - self.stroke_limit_m), self.wall_x_m)
        cup_open = self.wall_x_m - 0.5 * gap
        z = -0.25 * self.mass_size_m
        w = 0.1 * self.mass_size_m
        seg = [
            ((start, z), (tip, z)),
            ((tip, z - 0.8 * w), (tip, z + 0.8 * w)),
            ((cup_open, z - w), (self.wall_x_m, z - w)),
            ((cup_open, z + w), (self.wall_x_m, z + w)),
        ]
        out = np.zeros((len(seg), 2, 3))
        for k, ((x0, z0), (x1, z1)) in enumerate(seg):
            out[k, 0] = (x0, 0.0, z0)
            out[k, 1] = (x1, 0.0, z1)
        return out


def framed_camera(
    look_at: np.ndarray,
    direction: np.ndarray,
    x_range_m: tuple[float, float],
    width_px: float,
    height_px: float,
    fov_rad: float,
    panel_px: float,
    fill: float = 0.85,
) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and target that show ``x_range_m`` (the whole machine, from the
    pressure scale to the wall) across ``fill`` of the view left of the control panel.

    The camera keeps its ``direction`` (from the target to the camera) and its target's
    y and z; a pinhole at the target's depth maps the world's x to pixels.

    Returns
    -------
    position, look_at : ndarray
    """
    visible_px = max(width_px - panel_px, 250.0)
    x0, x1 = x_range_m
    metres_per_px = (x1 - x0) / (fill * visible_px)
    distance = metres_per_px * height_px / (2.0 * math.tan(fov_rad / 2.0))
    # The machine's centre at the centre of the visible part, left of the view's centre.
    target = np.array(look_at, dtype=float)
    target[0] = 0.5 * (x0 + x1) + 0.5 * (width_px - visible_px) * metres_per_px
    unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return target + distance * unit, target
