"""The GUI of one client: controls, live readouts, uPlot charts and the runs panel."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from .controls import CONTROLLER_LABELS, W1_SLIDER, W4_SLIDER, ControlValues, snap_horizon_s
from .live import LiveFrame
from .presets import TRAJECTORY_PRESETS

__all__ = ["ControlPanel", "LivePanel", "SPEEDS", "EXAGGERATIONS"]

SPEEDS = ("0.25x", "0.5x", "1x", "2x", "4x")
EXAGGERATIONS = ("1:1", "x2", "x5", "x10")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
_BAR = 1e5


class ControlPanel:
    """Controller, tuning, plant, trajectory and transport controls.

    Parameters
    ----------
    gui : viser.GuiApi
        ``client.gui`` of the session.
    on_settings : callable
        Called with the new :class:`ControlValues` after any tuning control moved.
    on_transport : callable
        Called with "play", "pause" or "reset".
    on_view : callable
        Called with (speed factor, position exaggeration) when either changes.
    """

    def __init__(self, gui: viser.GuiApi, on_settings: Callable[[ControlValues], None],
                 on_transport: Callable[[str], None],
                 on_view: Callable[[float, float], None]):
        self.gui = gui
        self._on_settings = on_settings
        self._on_view = on_view
        v = ControlValues()
        with gui.add_folder("Simulation"):
            self.play = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.reset = gui.add_button("Reset", icon=viser.Icon.REFRESH)
            self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1x")
            self.exaggeration = gui.add_dropdown("Position drawn", EXAGGERATIONS,
                                                 initial_value="1:1")
            self.plant = gui.add_dropdown("Plant", ("ideal", "hydraulic"), initial_value=v.plant)
            self.trajectory = gui.add_dropdown("Trajectory", tuple(TRAJECTORY_PRESETS),
                                               initial_value=v.trajectory)
        with gui.add_folder("Controller tuning"):
            self.controller = gui.add_dropdown("Controller", tuple(CONTROLLER_LABELS),
                                               initial_value=v.controller)
            self.w1 = gui.add_slider(
                "W1 (log10)", min=W1_SLIDER.off_exponent, max=W1_SLIDER.max_exponent,
                step=W1_SLIDER.step, initial_value=W1_SLIDER.position(v.w1),
                marks=((W1_SLIDER.off_exponent, "0"), (-6.0, "1e-6"), (-3.0, "1e-3"),
                       (0.0, "1")),
                hint="MPC1 weight on energy (1/J); the leftmost position is W1 = 0")
            self.delta = gui.add_slider("delta (mm)", min=0.5, max=20.0, step=0.5,
                                        initial_value=v.delta_mm,
                                        hint="MPC2 tracking bound abs(e) < delta")
            self.ts = gui.add_slider("T_s (s)", min=0.02, max=0.5, step=0.01,
                                     initial_value=v.sample_time_s, hint="MPC step")
            self.th = gui.add_slider("T_H (s)", min=0.1, max=3.0, step=0.05,
                                     initial_value=v.horizon_s,
                                     hint="MPC horizon, snapped to whole steps of T_s")
            self.w4 = gui.add_slider(
                "W4 (log10)", min=W4_SLIDER.off_exponent, max=W4_SLIDER.max_exponent,
                step=W4_SLIDER.step, initial_value=W4_SLIDER.position(v.w4),
                marks=((W4_SLIDER.off_exponent, "0"), (1.0, "10"), (2.0, "100"),
                       (4.0, "1e4")),
                hint="PID+FSA weight on shift loss (N/J); the leftmost position is W4 = 0")
            self.tuning = gui.add_markdown("")
            self.message = gui.add_markdown("")
        self._sync_visibility()
        for handle in (self.controller, self.w1, self.delta, self.ts, self.th, self.w4,
                       self.plant, self.trajectory):
            handle.on_update(lambda _: self._settings_changed())
        self.play.on_click(lambda _: on_transport(
            "pause" if self.play.label == "Pause" else "play"))
        self.reset.on_click(lambda _: on_transport("reset"))
        for handle in (self.speed, self.exaggeration):
            handle.on_update(lambda _: self._view_changed())

    def values(self) -> ControlValues:
        """The settings the controls show now."""
        return ControlValues(
            controller=self.controller.value, w1=W1_SLIDER.value(self.w1.value),
            delta_mm=float(self.delta.value), sample_time_s=float(self.ts.value),
            horizon_s=snap_horizon_s(self.th.value, self.ts.value),
            w4=W4_SLIDER.value(self.w4.value), plant=self.plant.value,
            trajectory=self.trajectory.value)

    def show_playing(self, playing: bool) -> None:
        """Label the play/pause button for the present state."""
        self.play.label = "Pause" if playing else "Play"
        self.play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def show_controller(self, label: str) -> None:
        """Set the controller dropdown back (when the chosen one is not available)."""
        if self.controller.value != label:
            self.controller.value = label
            self._sync_visibility()

    def _settings_changed(self) -> None:
        self._sync_visibility()
        values = self.values()
        self.tuning.content = (f"W1 = {values.w1:.3g} 1/J, T_H = {values.horizon_s:g} s "
                               f"({round(values.horizon_s / values.sample_time_s)} steps), "
                               f"W4 = {values.w4:.3g} N/J")
        self._on_settings(values)

    def _view_changed(self) -> None:
        speed = float(self.speed.value.rstrip("x"))
        exaggeration = 1.0 if self.exaggeration.value == "1:1" else float(
            self.exaggeration.value.lstrip("x"))
        self._on_view(speed, exaggeration)

    def _sync_visibility(self) -> None:
        kind = CONTROLLER_LABELS[self.controller.value]
        self.w1.visible = kind == "mpc1"
        self.delta.visible = kind == "mpc2"
        self.ts.visible = self.th.visible = kind != "pid"
        self.w4.visible = kind == "pid"


class LivePanel:
    """Readouts and uPlot charts over the sliding window."""

    def __init__(self, gui: viser.GuiApi, n_chambers: int):
        self.gui = gui
        self.readout = gui.add_markdown("starting...")
        self.status = gui.add_markdown("")
        empty = np.zeros(1)
        x_axis = {"x": {"time": False}}
        with gui.add_folder("Live plots"):
            self.position = gui.add_uplot(
                (empty, empty, empty),
                ({"label": "t (s)"}, {"label": "x (mm)", "stroke": _COLORS[0], "width": 1.5},
                 {"label": "x_ref (mm)", "stroke": _COLORS[1], "dash": (4.0, 3.0)}),
                title="position vs reference", scales=x_axis, aspect=2.0)
            self.level = gui.add_uplot(
                (empty, empty), ({"label": "t (s)"},
                                 {"label": "level", "stroke": _COLORS[2], "width": 1.5}),
                title="force level", scales=x_axis, aspect=2.5)
            self.pressures = gui.add_uplot(
                (empty,) * (n_chambers + 1),
                ({"label": "t (s)"},) + tuple(
                    {"label": f"p{i + 1} (bar)", "stroke": _COLORS[i % len(_COLORS)]}
                    for i in range(n_chambers)),
                title="chamber pressures", scales=x_axis, aspect=2.0)
            self.power = gui.add_uplot(
                (empty, empty, empty),
                ({"label": "t (s)"},
                 {"label": "power (kW)", "stroke": _COLORS[4], "scale": "kW"},
                 {"label": "energy (kJ)", "stroke": _COLORS[3], "scale": "kJ"}),
                title="line power and cumulative energy",
                scales={**x_axis, "kW": {"auto": True}, "kJ": {"auto": True}},
                axes=({}, {"scale": "kW", "label": "kW"},
                      {"scale": "kJ", "side": 1, "label": "kJ", "grid": {"show": False}}),
                aspect=2.0)

    def update_readouts(self, frame: LiveFrame, achieved_speed: float, speed: float,
                        behind: bool, playing: bool) -> None:
        """Show the running metrics, the settings in effect and the real-time state."""
        m = frame.metrics
        c = frame.config.controller
        tuning = {"pid": lambda: f"W4 {c.w4:.3g} N/J",
                  "mpc1": lambda: f"W1 {c.w1:.3g} 1/J, T_s {c.sample_time_s:g} s, "
                                  f"T_H {c.horizon_s:g} s",
                  "mpc2": lambda: f"delta {c.delta_m * 1e3:g} mm, T_s {c.sample_time_s:g} s, "
                                  f"T_H {c.horizon_s:g} s"}[c.kind]()
        self.readout.content = (
            f"**t** {frame.t_s:7.2f} s &nbsp; **e_rms** {m.e_rms_mm:.2f} mm &nbsp; "
            f"**e_max** {m.e_max_mm:.2f} mm  \n"
            f"**P_used** {m.p_used_kw:.2f} kW &nbsp; **E** {m.e_used_kj:.1f} kJ &nbsp; "
            f"**N_shift** {m.n_shift}  \n"
            f"**solve/step** {_duration(m.solve_time_last_s)} (mean "
            f"{_duration(m.solve_time_mean_s)}, max {_duration(m.solve_time_max_s)})  \n"
            f"**in effect:** {c.kind.upper()} {tuning}, {frame.config.plant.kind} plant")
        if frame.status != "running":
            state = f"**stopped:** {frame.message}"
        elif not playing:
            state = "paused"
        elif behind:
            state = (f"**BEHIND REAL TIME:** running at {achieved_speed:.2f}x of the "
                     f"{speed:g}x asked")
        else:
            state = f"real time {speed:g}x (achieved {achieved_speed:.2f}x)"
        self.status.content = state

    def update_plots(self, history: dict[str, np.ndarray]) -> None:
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
