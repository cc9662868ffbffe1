"""The GUI of one client: the tuning controls, the live readouts and the uPlot charts.

Layout (so that controls and readouts are on screen together down to a 768 px tall
window or a 900 px iframe): the readouts and the e(t) chart sit above a tab group;
the "Tune" tab holds the controls, "Plots" the other charts (see
:mod:`web.session` for the remaining tabs).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from typing import Any

import numpy as np
import viser

from ddc_core.config import BAR_PA as _BAR
from ddc_core.config import Mpc2Config
from ddc_core.units import MM_PER_M

from .controls import (
    CONTROLLER_LABELS,
    PLANT_KINDS,
    W1_SLIDER,
    W4_SLIDER,
    ControlValues,
    format_weight,
    snap_horizon_s,
)
from .error_chart import error_chart
from .live import LiveFrame, SettingsSpan
from .presets import TRAJECTORY_PRESETS
from .viser_private import element_uuid

__all__ = ["ControlPanel", "LivePanel", "PlotsPanel", "SPEEDS", "EXAGGERATIONS", "GRAPHICS"]

SPEEDS = ("0.05x", "0.1x", "0.25x", "0.5x", "1x", "2x", "4x")
EXAGGERATIONS = ("1:1", "x2", "x5", "x10")
GRAPHICS = ("auto", "full", "low")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
_X_AXIS: Any = {"x": {"time": False}}


class ControlPanel:
    """Transport, controller, tuning, plant, trajectory and view controls.

    Parameters
    ----------
    gui : viser.GuiApi
        ``client.gui`` of the session.
    on_settings : callable
        Called with the new :class:`ControlValues` after any tuning control moved.
    on_transport : callable
        Called with "play", "pause", "step", "reset" or "defaults".
    on_view : callable
        Called with (speed factor, position exaggeration, graphics mode) on a change.
    view_tab : viser.GuiTabHandle, optional
        Where "Position drawn" and "Graphics" go (default: with the other controls).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        on_settings: Callable[[ControlValues], None],
        on_transport: Callable[[str], None],
        on_view: Callable[[float, float, str], None],
        view_tab: viser.GuiTabHandle | None = None,
    ):
        self.gui = gui
        self._on_settings = on_settings
        self._on_view = on_view
        self._quiet = False
        # viser runs each input's callbacks on a thread pool: one at a time here.
        self._lock = threading.RLock()
        v = ControlValues()
        self.transport = gui.add_button_group(
            "Run",
            ("Pause", "Step", "Reset", "Defaults"),
            hint="Step: one controller sample (paused); "
            "Defaults: every setting back to its default",
        )
        self.speed = gui.add_dropdown(
            "Speed", SPEEDS, initial_value="1x", hint="below 1x: slow motion"
        )
        self.controller = gui.add_dropdown(
            "Controller", tuple(CONTROLLER_LABELS), initial_value=v.controller
        )
        self.w1 = gui.add_slider(
            "W1 slider",
            min=W1_SLIDER.off_exponent,
            max=W1_SLIDER.max_exponent,
            step=W1_SLIDER.step,
            initial_value=W1_SLIDER.position(v.w1),
            marks=(
                (W1_SLIDER.off_exponent, "0"),
                (-6.0, "1e-6"),
                (-4.0, "1e-4"),
                (W1_SLIDER.max_exponent, "1e-2"),
            ),
            hint="MPC1 weight on energy on a log scale; the leftmost position is W1 = 0",
        )
        self.w1_box = gui.add_text(
            "W1 (1/J)",
            format_weight(v.w1),
            hint=f"MPC1 weight on energy: 0 or {W1_SLIDER.low:g}..{W1_SLIDER.high:g} 1/J, "
            "applied on Enter",
        )
        self.delta = gui.add_slider(
            "delta (mm)",
            min=0.5,
            max=20.0,
            step=0.5,
            initial_value=v.delta_mm,
            hint="MPC2 tracking bound abs(e) < delta",
        )
        self.ts = gui.add_slider(
            "T_s (s)", min=0.02, max=0.5, step=0.01, initial_value=v.sample_time_s, hint="MPC step"
        )
        self.th = gui.add_slider(
            "T_H (s)",
            min=0.02,
            max=3.0,
            step=0.01,
            initial_value=v.horizon_s,
            hint="MPC horizon, snapped to whole steps of T_s",
        )
        self.w4 = gui.add_slider(
            "W4 slider",
            min=W4_SLIDER.off_exponent,
            max=W4_SLIDER.max_exponent,
            step=W4_SLIDER.step,
            initial_value=W4_SLIDER.position(v.w4),
            marks=((W4_SLIDER.off_exponent, "0"), (1.0, "10"), (2.0, "100"), (4.0, "1e4")),
            hint="PID+FSA weight on shift loss on a log scale; the leftmost position is 0",
        )
        self.w4_box = gui.add_text(
            "W4 (N/J)",
            format_weight(v.w4),
            hint=f"PID+FSA weight on shift loss: 0 or {W4_SLIDER.low:g}..{W4_SLIDER.high:g} "
            "N/J, applied on Enter",
        )
        # The exact weights in effect: typed values are kept as typed, the sliders only
        # show the nearest of their positions.
        self.weights = {"w1": v.w1, "w4": v.w4}
        self.weight_controls = {"w1": (self.w1, self.w1_box), "w4": (self.w4, self.w4_box)}
        self.message = gui.add_markdown("")
        self.plant = gui.add_dropdown("Plant", PLANT_KINDS, initial_value=v.plant)
        self.trajectory = gui.add_dropdown(
            "Trajectory", tuple(TRAJECTORY_PRESETS), initial_value=v.trajectory
        )
        # Position drawn and graphics sit in ``view_tab`` (the Plots tab), so that the
        # Tune tab fits a 768 px tall window.
        with view_tab if view_tab is not None else nullcontext():
            self.exaggeration = gui.add_dropdown(
                "Position drawn", EXAGGERATIONS, initial_value="1:1"
            )
            self.graphics = gui.add_dropdown(
                "Graphics",
                GRAPHICS,
                initial_value="auto",
                hint="low: the 3D view updated once a second, without the floor grid "
                "(auto: low when the browser renders WebGL in software)",
            )
            self.graphics_note = gui.add_markdown("")
        self.sliders = {element_uuid(s): s for s in (self.delta, self.ts, self.th)}
        self.weight_boxes = {
            element_uuid(box): name for name, (_, box) in self.weight_controls.items()
        }
        self._sync_visibility()
        for handle in (
            self.controller,
            self.delta,
            self.ts,
            self.th,
            self.plant,
            self.trajectory,
        ):
            handle.on_update(self._callback(self._settings_changed))
        for name, (slider, box) in self.weight_controls.items():
            slider.on_update(self._callback(self._weight_slider_moved, name))
            # Without the page script (or from a protocol client) the box's own updates.
            box.on_update(self._callback(self._weight_box_changed, name))
        self.transport.on_click(
            lambda e: on_transport(
                {"Pause": "pause", "Play": "play"}.get(e.target.value, e.target.value.lower())
            )
        )
        for handle in (self.speed, self.exaggeration, self.graphics):
            handle.on_update(lambda _: self._view_changed())

    def slider_units(self) -> dict[str, dict]:
        """Each slider's unit for the page (``aria-valuetext``); log sliders with the
        position that stands for 0."""
        units = {
            element_uuid(s): {"unit": _label_and_unit(s.label)[1].strip(), "log": False}
            for s in (self.delta, self.ts, self.th)
        }
        for name, (slider, box) in self.weight_controls.items():
            scale = W1_SLIDER if name == "w1" else W4_SLIDER
            unit = _label_and_unit(box.label)[1].strip()
            units[element_uuid(slider)] = {"unit": unit, "log": True, "off": scale.off_exponent}
        return units

    def values(self) -> ControlValues:
        """The settings the controls show now."""
        return ControlValues(
            controller=self.controller.value,
            w1=self.weights["w1"],
            delta_mm=float(self.delta.value),
            sample_time_s=float(self.ts.value),
            horizon_s=snap_horizon_s(self.th.value, self.ts.value),
            w4=self.weights["w4"],
            plant=self.plant.value,
            trajectory=self.trajectory.value,
        )

    def set_values(self, values: ControlValues) -> None:
        """Move every control to ``values`` and apply them once."""
        with self._lock:
            with self._quietly():
                _assign(self.controller, values.controller)
                self._show_weight("w1", values.w1)
                _assign(self.delta, values.delta_mm)
                _assign(self.ts, values.sample_time_s)
                _assign(self.th, values.horizon_s)
                self._show_weight("w4", values.w4)
                _assign(self.plant, values.plant)
                _assign(self.trajectory, values.trajectory)
            self._settings_changed()

    def set_view(self, speed: str | None = None, graphics: str | None = None) -> None:
        """Set the speed and graphics dropdowns (URL parameters)."""
        if speed is not None:
            _assign(self.speed, speed)
        if graphics is not None:
            _assign(self.graphics, graphics)

    def apply_typed(self, uuid: str, text: str) -> None:
        """A value typed into a slider's or a weight's box: applied if it is a number,
        clamped to the allowed range; the message says what happened in its units."""
        with self._lock:
            self._apply_typed(uuid, text)

    def _apply_typed(self, uuid: str, text: str) -> None:
        if uuid in self.weight_boxes:
            self._weight_typed(self.weight_boxes[uuid], text)
            return
        slider = self.sliders.get(uuid)
        if slider is None:
            return
        label, unit = _label_and_unit(slider.label)
        typed = _parse_number(text)
        if not math.isfinite(typed):
            self.message.content = (
                f"**{label}:** {text.strip()[:20]!r} is not a number; kept {slider.value:g}{unit}"
            )
            return
        value = min(max(typed, slider.min), slider.max)
        if value != typed:
            self.message.content = (
                f"**{label}:** {typed:g}{unit} is outside {slider.min:g}..{slider.max:g}"
                f"{unit}; set to {value:g}{unit}"
            )
        else:
            self.message.content = ""
        _assign(slider, value)

    def _weight_typed(self, name: str, text: str) -> None:
        slider, box = self.weight_controls[name]
        scale = W1_SLIDER if name == "w1" else W4_SLIDER
        label, unit = _label_and_unit(box.label)
        typed = _parse_number(text)
        if not math.isfinite(typed):
            kept = format_weight(self.weights[name])
            self.message.content = (
                f"**{label}:** {text.strip()[:20]!r} is not a number; kept {kept}{unit}"
            )
            with self._quietly():
                _assign(box, kept)
            return
        value = scale.clamp(typed)
        if value != typed:
            self.message.content = (
                f"**{label}:** {format_weight(typed)}{unit} is not 0 or within "
                f"{format_weight(scale.low)}..{format_weight(scale.high)}{unit}; "
                f"set to {format_weight(value)}{unit}"
            )
        else:
            self.message.content = ""
        with self._quietly():
            self._show_weight(name, value)
        self._settings_changed()

    def _callback(self, method: Callable[..., None], *args: Any) -> Callable[[Any], None]:
        """An input callback that runs ``method(*args)`` holding the panel's lock."""

        def run(_: Any) -> None:
            with self._lock:
                method(*args)

        return run

    @contextmanager
    def _quietly(self) -> Iterator[None]:
        """Move controls without their callbacks applying anything."""
        with self._lock:
            before, self._quiet = self._quiet, True
            try:
                yield
            finally:
                self._quiet = before

    def _weight_box_changed(self, name: str) -> None:
        if not self._quiet:
            self._weight_typed(name, self.weight_controls[name][1].value)

    def _weight_slider_moved(self, name: str) -> None:
        slider, box = self.weight_controls[name]
        scale = W1_SLIDER if name == "w1" else W4_SLIDER
        # viser runs callbacks late and out of order: a slider already at the position
        # of the weight in effect leaves that (possibly typed) weight as it is.
        if self._quiet or slider.value == scale.position(self.weights[name]):
            return
        self.weights[name] = scale.value(slider.value)
        with self._quietly():
            _assign(box, format_weight(self.weights[name]))
        self._settings_changed()

    def _show_weight(self, name: str, value: float) -> None:
        """Hold ``value`` exactly; its box shows it, its slider the nearest position."""
        slider, box = self.weight_controls[name]
        scale = W1_SLIDER if name == "w1" else W4_SLIDER
        self.weights[name] = value
        _assign(box, format_weight(value))
        _assign(slider, scale.position(value))

    def show_playing(self, playing: bool) -> None:
        """Label the play/pause button for the present state."""
        options = ("Pause" if playing else "Play", "Step", "Reset", "Defaults")
        if tuple(self.transport.options) != options:
            self.transport.options = options

    def _settings_changed(self) -> None:
        if self._quiet:
            return
        self._sync_visibility()
        values = self.values()
        if abs(self.th.value - values.horizon_s) > 1e-9:  # show the horizon that applies
            with self._quietly():
                _assign(self.th, values.horizon_s)
        self._on_settings(values)

    def _view_changed(self) -> None:
        speed = float(self.speed.value.rstrip("x"))
        exaggeration = (
            1.0 if self.exaggeration.value == "1:1" else float(self.exaggeration.value.lstrip("x"))
        )
        self._on_view(speed, exaggeration, self.graphics.value)

    def _sync_visibility(self) -> None:
        kind = CONTROLLER_LABELS[self.controller.value]
        self.w1.visible = self.w1_box.visible = kind == "mpc1"
        self.delta.visible = kind == "mpc2"
        self.ts.visible = self.th.visible = kind != "pid"
        self.w4.visible = self.w4_box.visible = kind == "pid"


def _parse_number(text: str) -> float:
    """The number in ``text`` (a decimal comma allowed), NaN when there is none."""
    try:
        return float(text.strip().replace(",", "."))
    except ValueError:
        return math.nan


def _series(series: tuple[dict, ...]) -> Any:
    """uPlot series built in a loop (viser types them as ``uplot.Series``)."""
    return series


def _assign(handle: Any, value: Any) -> None:
    """Set a GUI input's value (viser's stubs type ``value`` as read-only)."""
    handle.value = value


def _label_and_unit(label: str) -> tuple[str, str]:
    """("delta", " mm") from "delta (mm)"."""
    name, _, unit = label.partition(" (")
    unit = unit.rstrip(")")
    return name, f" {unit}" if unit else ""


def _tuning(frame: LiveFrame) -> str:
    c = frame.config.controller
    if c.kind == "pid":
        return f"W4 {format_weight(c.w4)} N/J"
    steps = f"T_s {c.sample_time_s:g} s, T_H {c.horizon_s:g} s"
    if c.kind == "mpc1":
        return f"W1 {format_weight(c.w1)} 1/J, {steps}"
    return f"delta {c.delta_m * 1e3:g} mm, {steps}"


class LivePanel:
    """Readouts, the state line and the e(t) chart: always on screen."""

    def __init__(self, gui: viser.GuiApi):
        empty = np.zeros(1)
        self.readout = gui.add_markdown("starting...")
        self.status = gui.add_markdown("")
        # One line on how the page renders (in place of viser's software-WebGL toast).
        self.render_note = ""
        # One chart for every controller: the series hold NaN where they have nothing
        # to draw, and the y-range is set from the data (web.error_chart).
        self.error = gui.add_uplot(
            (empty,) * 6,
            (
                {"label": "t (s)"},
                {"label": "e (mm)", "stroke": _COLORS[0], "width": 1.5},
                {"label": "+delta", "stroke": _COLORS[1], "dash": (4.0, 3.0)},
                {"label": "-delta", "stroke": _COLORS[1], "dash": (4.0, 3.0)},
                {"label": "beyond band", "stroke": _COLORS[4], "width": 2.5},
                {
                    "label": "controller samples",
                    "stroke": _COLORS[0],
                    "width": 0,
                    "points": {"show": True, "size": 4, "fill": _COLORS[0]},
                },
            ),
            title="tracking error e = x_ref - x",
            scales=self._scales(1.0),
            axes=self._axes(1.0, None),
            legend={"show": False},  # the note names the series: the panel stays short
            aspect=3.5,
        )
        self._y_limit = 1.0
        self._ticks: tuple[float, float | None] = (1.0, None)
        self.band_note = gui.add_markdown("")

    def update_readouts(
        self,
        frame: LiveFrame,
        figures,
        since: str,
        achieved_speed: float,
        speed: float,
        behind: bool,
        playing: bool,
    ) -> None:
        """Show the figures since the last change, the settings in effect and the state.

        ``figures`` is the :class:`~web.trials.Trial` under way; ``since`` says since when.
        """
        m = frame.metrics
        self.readout.content = (
            f"**t** {frame.t_s:7.2f} s &nbsp; **e_rms** {figures.e_rms_mm:.2f} mm &nbsp; "
            f"**e_max** {figures.e_max_mm:.2f} mm &nbsp; **P_used** "
            f"{figures.p_used_kw:.2f} kW &nbsp; **N_shift** {figures.n_shift}  \n"
            f"_{since}_ &nbsp; **E** {m.e_used_kj:.1f} kJ &nbsp; **solve/step** "
            f"{_duration(m.solve_time_last_s)} (max {_duration(m.solve_time_max_s)})  \n"
            f"**in effect:** {frame.config.controller.kind.upper()} {_tuning(frame)}, "
            f"{frame.config.plant.kind} plant"
        )
        if frame.status != "running":
            state = f"**stopped:** {frame.message}"
        elif not playing:
            state = "paused"
        elif behind:
            state = (
                f"**BEHIND REAL TIME:** running at {achieved_speed:.2f}x of the {speed:g}x asked"
            )
        else:
            state = f"real time {speed:g}x (achieved {achieved_speed:.2f}x)"
        if self.render_note:
            state += f" &nbsp; _{self.render_note}_"
        self.status.content = state

    @staticmethod
    def _scales(limit_mm: float) -> Any:
        return {**_X_AXIS, "y": {"auto": False, "range": (-limit_mm, limit_mm)}}

    @staticmethod
    def _axes(limit_mm: float, delta_mm: float | None) -> Any:
        """t and e titles, e ticks at 0 and +-limit, with MPC2 ticks at +-delta on the
        right-hand axis (a short chart would show "0" alone)."""
        band = (
            {"scale": "y", "side": 1, "label": "+-delta (mm)", "splits": (-delta_mm, delta_mm)}
            if delta_mm is not None
            else {"scale": "y", "side": 1, "show": False}
        )
        return (
            {"label": "t (s)"},
            {"scale": "y", "label": "e (mm)", "splits": (-limit_mm, 0.0, limit_mm)},
            {**band, "grid": {"show": False}},
        )

    def update_error(
        self, frame: LiveFrame, history: dict[str, np.ndarray], spans: Sequence[SettingsSpan]
    ) -> None:
        """Redraw e(t) in mm: the band at the delta in effect at each time, the part of
        e beyond it and a mark at each controller sample (:func:`web.error_chart`)."""
        chart = error_chart(history, spans)
        c = frame.config.controller
        delta = c.delta_m * MM_PER_M if isinstance(c, Mpc2Config) else None
        if chart.y_limit_mm != self._y_limit:
            self._y_limit = chart.y_limit_mm
            self.error.scales = self._scales(chart.y_limit_mm)
        if (chart.y_limit_mm, delta) != self._ticks:
            self._ticks = (chart.y_limit_mm, delta)
            self.error.axes = self._axes(chart.y_limit_mm, delta)
        self.error.data = chart.series
        note = ""
        if delta is not None:
            note = (
                f"_MPC2 keeps abs(e) < {delta:g} mm at its samples (dots, every "
                f"{c.sample_time_s:g} s); between them e can leave the red +-delta band "
                "(orange)._"
            )
        elif c.kind != "pid":
            note = "_dots: the controller's samples_"
        if self.band_note.content != note:
            self.band_note.content = note


class PlotsPanel:
    """Position, force level, pressures and power over the sliding window."""

    def __init__(self, gui: viser.GuiApi, n_chambers: int):
        empty = np.zeros(1)
        self.position = gui.add_uplot(
            (empty, empty, empty),
            (
                {"label": "t (s)"},
                {"label": "x (mm)", "stroke": _COLORS[0], "width": 1.5},
                {"label": "x_ref (mm)", "stroke": _COLORS[1], "dash": (4.0, 3.0)},
            ),
            title="position vs reference",
            scales=_X_AXIS,
            aspect=2.5,
        )
        self.level = gui.add_uplot(
            (empty, empty),
            ({"label": "t (s)"}, {"label": "level", "stroke": _COLORS[2], "width": 1.5}),
            title="force level",
            scales=_X_AXIS,
            aspect=3.0,
        )
        self.pressures = gui.add_uplot(
            (empty,) * (n_chambers + 1),
            _series(
                ({"label": "t (s)"},)
                + tuple(
                    {"label": f"p{i + 1} (bar)", "stroke": _COLORS[i % len(_COLORS)]}
                    for i in range(n_chambers)
                )
            ),
            title="chamber pressures",
            scales=_X_AXIS,
            aspect=2.5,
        )
        self.power = gui.add_uplot(
            (empty, empty, empty),
            (
                {"label": "t (s)"},
                {"label": "power (kW)", "stroke": _COLORS[4], "scale": "kW"},
                {"label": "energy (kJ)", "stroke": _COLORS[3], "scale": "kJ"},
            ),
            title="line power and cumulative energy",
            scales={**_X_AXIS, "kW": {"auto": True}, "kJ": {"auto": True}},
            axes=(
                {},
                {"scale": "kW", "label": "kW"},
                {"scale": "kJ", "side": 1, "label": "kJ", "grid": {"show": False}},
            ),
            aspect=2.5,
        )

    def update(self, history: dict[str, np.ndarray]) -> None:
        """Redraw the charts from the sliding window."""
        t = history["t_s"]
        self.position.data = (t, history["x_m"] * 1e3, history["x_ref_m"] * 1e3)
        self.level.data = (t, history["level"])
        n = len([k for k in history if k.startswith("p") and k.endswith("_pa")])
        self.pressures.data = (t,) + tuple(history[f"p{i + 1}_pa"] / _BAR for i in range(n))
        self.power.data = (t, history["power_w"] * 1e-3, history["energy_j"] * 1e-3)


def _duration(seconds: float) -> str:
    """A short time in the unit that shows it: us below 1 ms, else ms."""
    return f"{seconds * 1e6:.1f} us" if seconds < 1e-3 else f"{seconds * 1e3:.1f} ms"
