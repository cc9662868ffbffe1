"""The tuning controls of one client (the "Tune" tab).

Layout (so that controls and readouts are on screen together down to a 768 px tall
window or a 900 px iframe): the readouts and the e(t) chart (:mod:`web.readouts`) sit
above a tab group; the "Tune" tab holds these controls, "Plots" the view controls and
the other charts (see :mod:`web.session` for the remaining tabs).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from typing import Any

import viser

from .controls import (
    CONTROLLER_LABELS,
    GRAPHICS,
    PLANT_KINDS,
    SPEEDS,
    W1_SLIDER,
    W4_SLIDER,
    ControlValues,
    LogSlider,
    format_weight,
    snap_horizon_s,
)
from .presets import TRAJECTORY_PRESETS
from .viser_private import element_uuid

__all__ = ["ControlPanel", "EXAGGERATIONS"]

EXAGGERATIONS = ("1:1", "x2", "x5", "x10")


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
        self.w1, self.w1_box = _add_weight(
            gui,
            "W1",
            "1/J",
            W1_SLIDER,
            v.w1,
            ((-6.0, "1e-6"), (-4.0, "1e-4"), (W1_SLIDER.max_exponent, "1e-2")),
            "MPC1 weight on energy",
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
        self.w4, self.w4_box = _add_weight(
            gui,
            "W4",
            "N/J",
            W4_SLIDER,
            v.w4,
            ((1.0, "10"), (2.0, "100"), (4.0, "1e4")),
            "PID+FSA weight on shift loss",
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


def _add_weight(
    gui: viser.GuiApi,
    name: str,
    unit: str,
    scale: LogSlider,
    value: float,
    marks: tuple[tuple[float, str], ...],
    what: str,
) -> tuple[Any, Any]:
    """A weight's log slider (a quick way to move) and the box that shows and takes the
    weight in ``unit``."""
    slider = gui.add_slider(
        f"{name} slider",
        min=scale.off_exponent,
        max=scale.max_exponent,
        step=scale.step,
        initial_value=scale.position(value),
        marks=((scale.off_exponent, "0"), *marks),
        hint=f"{what} on a log scale; the leftmost position is {name} = 0",
    )
    box = gui.add_text(
        f"{name} ({unit})",
        format_weight(value),
        hint=f"{what}: 0 or {format_weight(scale.low)}..{format_weight(scale.high)} {unit}, "
        "applied on Enter",
    )
    return slider, box


def _parse_number(text: str) -> float:
    """The number in ``text`` (a decimal comma allowed), NaN when there is none."""
    try:
        return float(text.strip().replace(",", "."))
    except ValueError:
        return math.nan


def _assign(handle: Any, value: Any) -> None:
    """Set a GUI input's value (viser's stubs type ``value`` as read-only)."""
    handle.value = value


def _label_and_unit(label: str) -> tuple[str, str]:
    """("delta", " mm") from "delta (mm)"."""
    name, _, unit = label.partition(" (")
    unit = unit.rstrip(")")
    return name, f" {unit}" if unit else ""
