"""The "Tries" and "Lab" tabs of a session: trial history, presets, legend, export."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from .controls import ControlValues, format_weight
from .lab import LAB_PRESETS, LEGEND, LabPreset
from .trials import Trial

__all__ = ["TriesPanel", "LabPanel"]


def _try_label(trial: Trial) -> str:
    v = trial.values
    tuning = {
        "PID+FSA": f"W4 {format_weight(v.w4)}",
        "MPC1": f"W1 {format_weight(v.w1)}, T_s {v.sample_time_s:g}",
        "MPC2": f"delta {v.delta_mm:g} mm, T_s {v.sample_time_s:g}",
    }[v.controller]
    return f"#{trial.number} {v.controller} {tuning}"


class TriesPanel:
    """Each try's settings and figures, as a table and an energy-against-error chart.

    Parameters
    ----------
    gui : viser.GuiApi
        Where to add it (inside the "Tries" tab).
    on_back : callable
        Called with the :class:`ControlValues` of the try to go back to.
    on_export : callable
        Called with "csv" or "json".
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        on_back: Callable[[ControlValues], None],
        on_export: Callable[[str], None],
    ):
        empty = np.zeros(1)
        self.trials: list[Trial] = []
        self.chart = gui.add_uplot(
            (empty, empty),
            (
                {"label": "e_rms (mm)"},
                {
                    "label": "P_used (kW)",
                    "stroke": "#9467bd",
                    "width": 0,
                    "points": {"show": True, "size": 8, "fill": "#9467bd"},
                },
            ),
            title="tries: energy against error",
            scales={"x": {"time": False}},
            axes=({"label": "e_rms (mm)"}, {"label": "P_used (kW)"}),
            aspect=2.2,
        )
        self.table = gui.add_markdown(
            "_one try per whole loop of the trajectory (38 s of the paper's, from a loop "
            "start); a change of settings ends the try under way (kept when 2 s or more, "
            "flagged partial)_"
        )
        gui.add_markdown(
            "_P_used is the net power drawn from the lines over the try: below zero when "
            "the lines took back more than they gave, as when the load runs back toward the "
            "spring's rest over a short partial try; over a whole loop it is positive._"
        )
        self.back = gui.add_dropdown("Back to try", ("-",), initial_value="-")
        self.export = gui.add_button_group("Export tries", ("CSV", "JSON"))
        self.back.on_update(lambda _: self._back(on_back))
        self.export.on_click(lambda e: on_export(e.target.value.lower()))

    def _back(self, on_back: Callable[[ControlValues], None]) -> None:
        for trial in self.trials:
            if _try_label(trial) == self.back.value:
                on_back(trial.values)
                return

    def show(self, trials: list[Trial]) -> None:
        """Show ``trials`` (call when the list grew)."""
        self.trials = list(trials)
        if not trials:
            return
        ordered = sorted(trials, key=lambda t: t.e_rms_mm)
        self.chart.data = (
            np.array([t.e_rms_mm for t in ordered]),
            np.array([t.p_used_kw for t in ordered]),
        )
        lines = [
            "| # | settings | span s | e_rms mm | e_max mm | P_used kW | N_shift |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {t.number} | {_try_label(t).split(' ', 1)[1]} | {t.start_s:.1f}-{t.end_s:.1f}"
            f"{'' if t.whole else ' partial'} | {t.e_rms_mm:.2f} | {t.e_max_mm:.2f} | "
            f"{t.p_used_kw:.2f} | {t.n_shift} |"
            for t in trials[::-1][:12]
        ]
        self.table.content = "\n".join(lines)
        self.back.options = ("-",) + tuple(_try_label(t) for t in trials[::-1])


class LabPanel:
    """Presets (the paper's starred settings), the legend and the live-window export.

    "Preset" sets the controller and its tuning only; "Whole preset" also sets the
    plant and the trajectory. ``on_preset`` is called with (preset, whole).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        on_preset: Callable[[LabPreset, bool], None],
        on_export: Callable[[str], None],
    ):
        titles = {p.title: p for p in LAB_PRESETS.values()}
        self.preset = gui.add_dropdown(
            "Preset",
            ("-",) + tuple(titles),
            initial_value="-",
            hint="the starred settings of the paper's Table 3: controller and tuning only; "
            "plant and trajectory stay as they are",
        )
        self.whole_preset = gui.add_dropdown(
            "Whole preset",
            ("-",) + tuple(titles),
            initial_value="-",
            hint="the same settings, and the ideal plant and the paper's 38 s trajectory",
        )
        self.export = gui.add_button_group(
            "Export window", ("CSV", "JSON"), hint="the last 10 s of samples, with e(t)"
        )
        self.export_loop = gui.add_button_group(
            "Export last loop",
            ("CSV", "JSON"),
            hint="every sample of the last whole loop of the trajectory (38 s of the paper's)",
        )
        self.notes = gui.add_markdown("")
        gui.add_markdown(LEGEND)

        def chosen(dropdown: viser.GuiDropdownHandle, whole: bool) -> None:
            if dropdown.value in titles:
                on_preset(titles[dropdown.value], whole)

        self.preset.on_update(lambda _: chosen(self.preset, False))
        self.whole_preset.on_update(lambda _: chosen(self.whole_preset, True))
        self.export.on_click(lambda e: on_export(e.target.value.lower()))
        self.export_loop.on_click(lambda e: on_export("loop-" + e.target.value.lower()))
