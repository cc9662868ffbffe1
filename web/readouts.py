"""The live readouts, the e(t) chart (always on screen) and the Plots tab's charts."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import viser

from ddc_core.config import Mpc2Config
from ddc_core.units import BAR_PA, J_PER_KJ, MM_PER_M, MS_PER_S, W_PER_KW

from .controls import format_weight
from .error_chart import error_chart
from .live import LiveFrame, SettingsSpan

__all__ = ["LivePanel", "PlotsPanel"]

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
_X_AXIS: Any = {"x": {"time": False}}


def _series(series: tuple[dict, ...]) -> Any:
    """uPlot series built in a loop (viser types them as ``uplot.Series``)."""
    return series


def _tuning(frame: LiveFrame) -> str:
    c = frame.config.controller
    if c.kind == "pid":
        return f"W4 {format_weight(c.w4)} N/J"
    steps = f"T_s {c.sample_time_s:g} s, T_H {c.horizon_s:g} s"
    if c.kind == "mpc1":
        return f"W1 {format_weight(c.w1)} 1/J, {steps}"
    return f"delta {c.delta_m * MM_PER_M:g} mm, {steps}"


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
                {"label": "+delta", "stroke": _COLORS[1], "width": 1.5, "dash": (4.0, 3.0)},
                {"label": "-delta", "stroke": _COLORS[1], "width": 1.5, "dash": (4.0, 3.0)},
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
        self.position.data = (t, history["x_m"] * MM_PER_M, history["x_ref_m"] * MM_PER_M)
        self.level.data = (t, history["level"])
        n = len([k for k in history if k.startswith("p") and k.endswith("_pa")])
        self.pressures.data = (t,) + tuple(history[f"p{i + 1}_pa"] / BAR_PA for i in range(n))
        self.power.data = (t, history["power_w"] / W_PER_KW, history["energy_j"] / J_PER_KJ)


def _duration(seconds: float) -> str:
    """A short time in the unit that shows it: us below 1 ms, else ms."""
    return f"{seconds * 1e6:.1f} us" if seconds < 1e-3 else f"{seconds * MS_PER_S:.1f} ms"
