"""The 3D DDC scene of one client: built once from the layout, updated per frame.

Only what changed is sent: viser skips a property assignment equal to the present
value, and colours are whole RGB values, so a level held still costs no messages
beyond the moving parts and the labels.

What the browser draws per frame is kept cheap for software GL (measured in
SwiftShader, see docs/dashboard.md): :func:`configure_lighting` lights the scene with
a hemisphere light and the default lights without shadows instead of viser's image
based environment map and shadow cascades, and the floor grid (a shader over most of
the view) is drawn only in full graphics, once the browser has said it renders on a
GPU (:meth:`DdcScene.show_grid`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from ddc_core.config import BAR_PA as _BAR
from ddc_core.config import SystemConfig

from .geometry import CylinderLayout, pressure_rgb, valve_rgb
from .live import LiveFrame

__all__ = ["DdcScene", "configure_lighting"]

_ROOT = "/ddc"
_LINE_RGB = (120, 120, 130)
_BODY_RGB = (170, 190, 210)
_GHOST_RGB = (255, 80, 60)
_SCALE_STEPS = 9
# Shadows cost a second render pass, and software GL (no GPU) pays for it per frame.
_NO_SHADOW: dict[str, Any] = {"cast_shadow": False, "receive_shadow": False}


def configure_lighting(scene: viser.SceneApi) -> None:
    """Light ``scene`` (the server's, for every tab) without an environment map or
    shadows: each costs software GL a pass per frame, and no mesh here casts one."""
    scene.configure_environment_map(hdri=None)
    scene.configure_default_lights(enabled=True, cast_shadow=False)
    scene.add_light_hemisphere("/light", intensity=2.0)


def _unit_box(direction: float, depth_m: float, height_m: float):
    """A box mesh from x = 0 to x = direction (one metre), centred in y and z."""
    x = np.array([0.0, direction])
    y = np.array([-depth_m / 2, depth_m / 2])
    z = np.array([-height_m / 2, height_m / 2])
    vertices = np.array(
        [(x[i], y[j], z[k]) for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float32
    )
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array(
        [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads], dtype=np.uint32
    )
    if direction < 0:  # mirrored in x: keep the faces' normals pointing outwards
        faces = faces[:, ::-1].copy()
    return vertices, faces


class DdcScene:
    """The DDC schematic on ``scene`` (a client's :class:`viser.SceneApi`).

    Parameters
    ----------
    scene : viser.SceneApi
        Where to draw (``client.scene`` for a per-session scene).
    system : SystemConfig
        The cylinder, load and lines to draw.
    """

    def __init__(self, scene: viser.SceneApi, system: SystemConfig):
        self.scene = scene
        self.system = system
        self.layout = CylinderLayout.from_system(system)
        self.p_min_pa = min(system.line_pressures_pa)
        self.p_max_pa = max(system.line_pressures_pa)
        self.exaggeration = 1.0
        self.updates = 0  # frames shown (update calls), for the pacing
        self._sent: dict = {}
        self.grid = scene.add_grid(
            "/grid", width=4.0, height=2.0, cell_size=0.1, position=(0.4, 0.0, -0.62), visible=False
        )
        self._build()

    # -- construction ---------------------------------------------------------------

    def _build(self) -> None:
        lay, sc = self.layout, self.scene
        height, depth = lay.body_height_m, lay.depth_m
        body_len = lay.right_cap_x_m - lay.left_cap_x_m
        self._box(
            f"{_ROOT}/body",
            color=_BODY_RGB,
            dimensions=(body_len + 0.04, depth + 0.02, height + 0.02),
            opacity=0.18,
        )
        for x in (lay.left_cap_x_m - 0.01, lay.right_cap_x_m + 0.01):
            self._box(
                f"{_ROOT}/cap_{'l' if x < 0 else 'r'}",
                color=(110, 120, 135),
                dimensions=(0.02, depth + 0.02, height + 0.02),
                position=(x, 0, 0),
            )
        # Each chamber is a unit-length box mesh anchored at its cap and scaled in x to
        # the chamber's length: one message moves its piston end. Its label sits in
        # the part of the chamber that the stroke never uncovers.
        self.chambers = []
        self.chamber_labels = []
        for i, (z, h, d) in enumerate(
            zip(lay.lane_z_m, lay.lane_heights_m, lay.directions, strict=False)
        ):
            cap = lay.left_cap_x_m if d > 0 else lay.right_cap_x_m
            vertices, faces = _unit_box(d, depth * 0.96, h * 0.94)
            self.chambers.append(
                self._mesh_simple(
                    f"{_ROOT}/chamber_{i + 1}",
                    vertices=vertices,
                    faces=faces,
                    color=(128, 128, 128),
                    flat_shading=True,
                    position=(cap, 0.0, float(z)),
                    scale=(lay.half_length_m, 1.0, 1.0),
                )
            )
            always_inside = cap + d * (lay.half_length_m - lay.stroke_limit_m) / 2
            self.chamber_labels.append(
                sc.add_label(
                    f"{_ROOT}/chamber_{i + 1}_label",
                    f"p{i + 1}",
                    position=(always_inside, -depth / 2 - 0.01, float(z)),
                    anchor="center-left" if d > 0 else "center-right",
                    font_screen_scale=0.7,
                )
            )
        self.moving = sc.add_frame(f"{_ROOT}/moving", show_axes=False)
        self._box(
            f"{_ROOT}/moving/piston",
            color=(60, 70, 85),
            dimensions=(lay.piston_thickness_m, depth, height),
        )
        rod_wxyz = (np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0)  # cylinder axis -> x
        self._cylinder(
            f"{_ROOT}/moving/rod",
            radius=lay.rod_radius_m,
            height=lay.rod_length_m,
            color=(150, 155, 165),
            wxyz=rod_wxyz,
            position=(lay.rod_centre_x(0.0), 0, 0),
        )
        m = lay.mass_size_m
        self._box(
            f"{_ROOT}/moving/mass",
            color=(90, 110, 160),
            dimensions=(m, m, m),
            position=(lay.mass_centre_x(0.0), 0, 0),
        )
        self.mass_label = sc.add_label(
            f"{_ROOT}/moving/mass_label",
            "x",
            position=(lay.mass_centre_x(0.0), 0, m / 2 + 0.04),
            anchor="bottom-center",
        )
        self.ghost = self._box(
            f"{_ROOT}/ghost",
            color=_GHOST_RGB,
            dimensions=(m, m, m),
            wireframe=True,
            position=(lay.mass_centre_x(0.0), 0, 0),
        )
        self.ghost_label = sc.add_label(
            f"{_ROOT}/ghost/label",
            "reference",
            position=(0, 0, -m / 2 - 0.04),
            anchor="top-center",
            font_screen_scale=0.7,
        )
        self._box(
            f"{_ROOT}/wall",
            color=(100, 100, 100),
            dimensions=(0.03, m * 1.4, m * 1.4),
            position=(lay.wall_x_m + 0.015, 0, 0),
        )
        self.spring = sc.add_line_segments(
            f"{_ROOT}/spring",
            lay.spring_segments(0.0),
            colors=(200, 160, 40),
            thickness=3.0,
            thickness_units="screen",
        )
        damper = lay.damper_segments(0.0)
        sc.add_line_segments(
            f"{_ROOT}/moving/damper_rod",
            damper[:2],
            colors=(70, 70, 70),
            thickness=3.0,
            thickness_units="screen",
        )
        sc.add_line_segments(
            f"{_ROOT}/damper_cup",
            damper[2:],
            colors=(70, 70, 70),
            thickness=3.0,
            thickness_units="screen",
        )
        self._build_lines_and_valves()
        self._build_pressure_scale()
        self.level_label = sc.add_label(
            f"{_ROOT}/level_label",
            "level",
            position=(lay.left_cap_x_m, 0, height / 2 + 0.08),
            anchor="bottom-left",
        )
        self.scale_label = sc.add_label(
            f"{_ROOT}/scale_label",
            "x drawn 1:1",
            position=(lay.left_cap_x_m, 0, height / 2 + 0.03),
            anchor="bottom-left",
            font_screen_scale=0.7,
        )

    def _build_lines_and_valves(self) -> None:
        lay, sc = self.layout, self.scene
        valves = lay.valve_positions()
        n, m = valves.shape[:2]
        x0, x1 = lay.left_cap_x_m - 0.1, lay.right_cap_x_m + 0.1
        line_rgb = pressure_rgb(self.system.line_pressures_pa, self.p_min_pa, self.p_max_pa)
        for j, y in enumerate(lay.line_y_m):
            self._cylinder(
                f"{_ROOT}/line_{j + 1}",
                radius=0.012,
                height=x1 - x0,
                color=tuple(int(c) for c in line_rgb[j]),
                wxyz=(np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0),
                position=((x0 + x1) / 2, y, lay.manifold_z_m),
            )
            sc.add_label(
                f"{_ROOT}/line_{j + 1}_label",
                f"line {j + 1}: {self.system.line_pressures_pa[j] / _BAR:g} bar",
                position=(x0 - 0.02, y, lay.manifold_z_m),
                anchor="center-right",
                font_screen_scale=0.7,
            )
        segments = []
        for i in range(n):
            port = (lay.port_x_m[i], 0.0, lay.lane_z_m[i])
            top = (lay.port_x_m[i], 0.0, valves[i, 0, 2] + 0.03)
            segments.append((port, top))
            segments.append(
                (
                    (lay.port_x_m[i], lay.line_y_m[0], top[2]),
                    (lay.port_x_m[i], lay.line_y_m[-1], top[2]),
                )
            )
            for j in range(m):
                segments.append(
                    (
                        valves[i, j] + (0, 0, 0.03),
                        (valves[i, j][0], valves[i, j][1], lay.manifold_z_m),
                    )
                )
        sc.add_line_segments(
            f"{_ROOT}/hoses",
            np.asarray(segments, dtype=float),
            colors=_LINE_RGB,
            thickness=2.0,
            thickness_units="screen",
        )
        self.valves = [
            [
                self._box(
                    f"{_ROOT}/valve_{i + 1}_{j + 1}",
                    color=(90, 90, 90),
                    dimensions=(0.05, 0.05, 0.05),
                    position=valves[i, j],
                )
                for j in range(m)
            ]
            for i in range(n)
        ]
        for i in range(n):  # Vi.j: chamber i to line j (the legend says so)
            for j in range(m):
                sc.add_label(
                    f"{_ROOT}/valve_{i + 1}_{j + 1}_label",
                    f"V{i + 1}.{j + 1}",
                    position=valves[i, j] + (0.0, 0.0, -0.045),
                    anchor="top-center",
                    font_screen_scale=0.55,
                )

    def _build_pressure_scale(self) -> None:
        lay, sc = self.layout, self.scene
        x = lay.left_cap_x_m - 0.35
        z0 = -lay.body_height_m / 2
        step = lay.body_height_m * 1.6 / _SCALE_STEPS
        pressures = np.linspace(self.p_min_pa, self.p_max_pa, _SCALE_STEPS)
        colors = pressure_rgb(pressures, self.p_min_pa, self.p_max_pa)
        for k, rgb in enumerate(colors):
            self._box(
                f"{_ROOT}/scale/step_{k}",
                color=tuple(int(c) for c in rgb),
                dimensions=(0.04, 0.04, step),
                position=(x, 0, z0 + (k + 0.5) * step),
            )
        for p in self.system.line_pressures_pa:
            frac = (p - self.p_min_pa) / (self.p_max_pa - self.p_min_pa)
            sc.add_label(
                f"{_ROOT}/scale/tick_{p / _BAR:g}",
                f"{p / _BAR:g} bar",
                position=(x + 0.03, 0, z0 + step * (0.5 + frac * (_SCALE_STEPS - 1))),
                anchor="center-left",
                font_screen_scale=0.7,
            )
        sc.add_label(
            f"{_ROOT}/scale/title",
            "chamber pressure",
            position=(x, 0, z0 + step * _SCALE_STEPS + 0.03),
            anchor="bottom-center",
            font_screen_scale=0.7,
        )

    # -- per frame ------------------------------------------------------------------

    def _box(self, name: str, **kwargs: Any) -> Any:
        return self.scene.add_box(name, **{**_NO_SHADOW, **kwargs})

    def _cylinder(self, name: str, **kwargs: Any) -> Any:
        return self.scene.add_cylinder(name, **{**_NO_SHADOW, **kwargs})

    def _mesh_simple(self, name: str, **kwargs: Any) -> Any:
        return self.scene.add_mesh_simple(name, **{**_NO_SHADOW, **kwargs})

    def _set(self, handle, attr: str, value) -> None:
        """Assign ``handle.attr = value`` only when it differs from what was last sent
        (cheaper than letting viser compare)."""
        key = (id(handle), attr)
        if self._sent.get(key) != value:
            setattr(handle, attr, value)
            self._sent[key] = value

    def update(self, frame: LiveFrame) -> None:
        """Show ``frame``: piston, rod, mass, chambers, valves, ghost and labels."""
        self.updates += 1
        lay = self.layout
        xd = round(lay.display_x(frame.x_m, self.exaggeration), 5)
        self._set(self.moving, "position", (xd, 0.0, 0.0))
        _, lengths = lay.chamber_extents(xd)
        colors = pressure_rgb(frame.pressures_pa, self.p_min_pa, self.p_max_pa)
        for i, chamber in enumerate(self.chambers):
            self._set(chamber, "scale", (round(float(lengths[i]), 5), 1.0, 1.0))
            self._set(chamber, "color", tuple(int(c) for c in colors[i]))
            self._set(
                self.chamber_labels[i], "text", f"p{i + 1} {frame.pressures_pa[i] / _BAR:5.1f} bar"
            )
        vcol = valve_rgb(frame.valve_openings)
        for i, row in enumerate(self.valves):
            for j, box in enumerate(row):
                self._set(box, "color", tuple(int(c) for c in vcol[i, j]))
        xr = round(lay.display_x(frame.x_ref_m, self.exaggeration), 5)
        self._set(self.ghost, "position", (lay.mass_centre_x(xr), 0.0, 0.0))
        if self._sent.get("spring_x") != xd:
            self.spring.points = lay.spring_segments(xd).astype(np.float32)
            self._sent["spring_x"] = xd
        self._set(
            self.mass_label,
            "text",
            f"x {frame.x_m * 1e3:+7.2f} mm  ref {frame.x_ref_m * 1e3:+7.2f} mm",
        )
        self._set(
            self.level_label,
            "text",
            f"level {frame.level}/{self.system.level_count}   F {frame.force_n / 1e3:+7.1f} kN",
        )

    def show_grid(self, visible: bool) -> None:
        """Draw the floor grid (full graphics) or not (low graphics)."""
        self._set(self.grid, "visible", bool(visible))

    def set_exaggeration(self, factor: float) -> None:
        """Draw the position ``factor`` times enlarged (clipped to the stroke)."""
        self.layout.display_x(0.0, factor)
        self.exaggeration = float(factor)
        self._set(
            self.scale_label,
            "text",
            "x drawn 1:1" if factor == 1 else f"x drawn x{factor:g} (clipped to the stroke)",
        )
