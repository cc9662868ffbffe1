"""The Class tab: the challenge and, for lecturer keys, the whole class's tries.

Contract (the ``server`` package implements it, docs/api.md "Roles, tries and the class
routes"): ``GET /v1/challenge`` gives any key the target, the best P_used so far and its
own rank; ``GET /v1/class/tries`` and ``/v1/class/ranking`` answer a lecturer key (403
to students); ``PUT``/``DELETE /v1/class/challenge`` set and clear the target and
``GET /v1/class/tries.csv`` is the class's export.

A :class:`ClassFeed` thread fetches these every ``period_s`` with the session's key; the
session thread shows what it fetched (:meth:`ClassPanel.refresh`), so no frame waits on
the network. The chart puts every try of the class at (e_rms, P_used), one series per
controller family, over two references: the paper's starred points and the project's
fronts (:mod:`web.class_fronts`); projector mode hides the names in the table.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import httpx
import numpy as np
import viser

from ddc_core.reproduce.paper_data import TABLE3

from .class_fronts import FRONTS_CAPTION, TUNING_HISTORY, project_fronts
from .poller import Poller
from .runs import RunsClient

__all__ = ["ClassFeed", "ClassPanel", "ClassView", "class_table", "chart_data", "FAMILIES", "STARS"]

FAMILIES = ("PID+FSA", "MPC1", "MPC2")
_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#000000")
# The paper's starred settings (Table 3 of "Energy Optimal Tracking Control with
# Discrete Fluid Power Systems using Model Predictive Control", hydraulic plant): the
# chart's references, at (e_rms mm, P_used kW); the table gives the mean squared error.
STARS = tuple((math.sqrt(row[5]), row[4]) for row in TABLE3 if row[8])
SORTS = {"P_used": "p_used_kw", "e_rms": "e_rms_mm", "e_max": "e_max_mm", "N_shift": "n_shift"}
_TABLE_ROWS = 40


@dataclass(frozen=True)
class ClassView:
    """What the feed last fetched: the challenge status and, for lecturers, the class."""

    status: dict = field(default_factory=dict)
    lecturer: bool = False
    tries: tuple[dict, ...] = ()
    ranking: tuple[dict, ...] = ()
    error: str = ""
    version: int = 0


class ClassFeed(Poller):
    """Fetches the class's state for one key in its own thread, through ``api`` (the
    dashboard's :class:`~web.runs.RunsClient`) every ``period_s``."""

    def __init__(self, api: RunsClient, period_s: float = 2.0):
        super().__init__(period_s, "ddc-class-feed")
        self.api = api
        self.key: str | None = None
        self.view = ClassView()
        self.start_polling()

    def request(self, method: str, path: str, **kwargs) -> httpx.Response:
        """One call of the API with this feed's key."""
        return self.api.request(method, path, self.key, **kwargs)

    def use_key(self, key: str | None) -> None:
        """Fetch with ``key`` from now on (None: fetch nothing)."""
        if key != self.key:
            self.key = key
            self.view = ClassView(version=self.view.version + 1)
            self._wake.set()

    def _fetch(self) -> ClassView:
        status = self.request("GET", "/v1/challenge")
        status.raise_for_status()
        tries = self.request("GET", "/v1/class/tries")
        if tries.status_code == 403:
            return ClassView(status=status.json())
        tries.raise_for_status()
        ranking = self.request("GET", "/v1/class/ranking")
        ranking.raise_for_status()
        return ClassView(status.json(), True, tuple(tries.json()), tuple(ranking.json()))

    def poll(self) -> None:
        """Fetch with the key in use; the view changes only when what it shows did."""
        if self.key is None:
            return
        try:
            new = self._fetch()
        except (httpx.HTTPError, ValueError) as exc:
            new = ClassView(error=f"class not reachable: {exc}")
        old = self.view
        if replace(new, version=old.version) != old:
            self.view = replace(new, version=old.version + 1)


def chart_data(
    tries: list[dict], fronts: dict[str, tuple[tuple[float, float], ...]]
) -> tuple[np.ndarray, ...]:
    """The chart's e_rms, then P_used of each family's tries, of the paper's stars and
    of each family's front in ``fronts`` (FAMILIES order; NaN where a point belongs to
    another series), in order of e_rms."""
    points = [
        (t["e_rms_mm"], FAMILIES.index(t["settings"]["controller"]), t["p_used_kw"]) for t in tries
    ]
    points += [(x, len(FAMILIES), y) for x, y in STARS]
    points += [
        (x, len(FAMILIES) + 1 + i, y)
        for i, family in enumerate(FAMILIES)
        for x, y in fronts.get(family, ())
    ]
    points.sort()
    ys = np.full((2 * len(FAMILIES) + 1, len(points)), np.nan)
    for i, (_, series, y) in enumerate(points):
        ys[series, i] = y
    return (np.array([x for x, _, _ in points]), *ys)


def challenge_text(status: dict) -> str:
    """The challenge and the reader's standing, in Markdown."""
    c = status.get("challenge")
    if not c:
        return "_no challenge set_"
    best, rank = status.get("best_p_used_kw"), status.get("your_rank")
    lines = [
        f"**Challenge:** {c['plant']} plant, e_max <= {c['e_max_mm']:g} mm"
        f"{' over a whole loop' if c.get('whole_loop') else ''}, least P_used",
        f"{status.get('qualifying', 0)} tries meet it; best P_used "
        + (f"{best:.3f} kW" if best is not None else "-"),
        f"your rank: {rank} ({status['your_best_p_used_kw']:.3f} kW)"
        if rank
        else "your rank: none of your tries meets it yet",
    ]
    return "\n\n".join(lines)


def class_table(tries: list[dict], sort: str, projector: bool) -> str:
    """A Markdown table of the class's tries, sorted by ``sort`` (a key of SORTS)."""
    if not tries:
        return "_no tries in the class yet_"
    ordered = sorted(tries, key=lambda t: t[SORTS[sort]])[:_TABLE_ROWS]
    who = "#" if projector else "student"
    lines = [
        f"| {who} | controller | plant | e_rms mm | e_max mm | P_used kW | N_shift |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, t in enumerate(ordered, start=1):
        s = t["settings"]
        name = str(n) if projector else t["student"].replace("|", "/")
        lines.append(
            f"| {name} | {s['controller']} | {s['plant']} | {t['e_rms_mm']:.2f} | "
            f"{t['e_max_mm']:.2f} | {t['p_used_kw']:.3f} | {t['n_shift']} |"
        )
    return "\n".join(lines)


class ClassPanel:
    """The Class tab of one session.

    Parameters
    ----------
    gui : viser.GuiApi
        The session's ``client.gui``.
    feed : ClassFeed or None
        The API's class state, or None when the dashboard has no API.
    on_input : callable
        Called on every user action here (keeps the session from idling out).
    send_file : callable
        ``(name, content)``: sends a download to the browser.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        feed: ClassFeed | None,
        on_input: Callable[[], None],
        send_file: Callable[[str, bytes], None],
    ):
        self.feed = feed
        self._on_input = on_input
        self._send_file = send_file
        self.shown = -1
        self.status = gui.add_markdown(
            "_enter your API key (Runs tab) to see the challenge_"
            if feed
            else "_job API not connected_"
        )
        self.fronts = project_fronts()
        with gui.add_folder("Lecturer", visible=False) as self.lecturer:
            empty = np.zeros(1)
            series: Any = ({"label": "e_rms (mm)"},) + tuple(
                {
                    "label": f"{name} P_used (kW)",
                    "stroke": colour,
                    "width": 0,
                    "points": {"show": True, "size": 8, "fill": colour},
                }
                for name, colour in zip((*FAMILIES, "paper *"), _COLOURS, strict=True)
            )
            series += tuple(
                {
                    "label": f"{name} project front (kW)",
                    "stroke": colour,
                    "width": 1.5,
                    "dash": [6, 4],
                    "spanGaps": True,
                    "points": {"show": False},
                }
                for name, colour in zip(FAMILIES, _COLOURS, strict=False)
            )
            references = (
                FRONTS_CAPTION if self.fronts else f"project's fronts: no {TUNING_HISTORY.name}"
            )
            self.chart = gui.add_uplot(
                (empty,) * len(series),
                series,
                title=f"class: energy against error ({references})",
                scales={"x": {"time": False}},
                axes=({"label": "e_rms (mm)"}, {"label": "P_used (kW)"}),
                aspect=2.0,
            )
            self.projector = gui.add_checkbox("Projector mode (hide names)", False)
            self.sort = gui.add_dropdown("Sort by", tuple(SORTS), initial_value="P_used")
            self.table = gui.add_markdown("")
            self.export = gui.add_button("Export class CSV")
            self.plant = gui.add_dropdown("Challenge plant", ("hydraulic", "ideal", "lag"))
            self.e_max = gui.add_number("Challenge e_max (mm)", 3.0, min=0.01, max=1000.0)
            self.whole = gui.add_checkbox("Challenge: whole loops only", True)
            self.set = gui.add_button_group("Challenge", ("Set", "Clear"))
            self.ranking = gui.add_markdown("")
        for control in (self.projector, self.sort):
            control.on_update(lambda _: self._on_view())
        self.export.on_click(lambda _: self._export())
        self.set.on_click(lambda e: self._challenge(e.target.value))

    def refresh(self, key: str | None) -> None:
        """Use ``key``; show what the feed fetched if it changed (session thread)."""
        if self.feed is None:
            return
        self.feed.use_key(key)
        if self.feed.view.version != self.shown:
            self._redraw()

    def _on_view(self) -> None:
        self._on_input()
        self._redraw()

    def _redraw(self) -> None:
        if self.feed is None:
            return
        view = self.feed.view
        self.shown = view.version
        self.status.content = view.error or challenge_text(view.status)
        self.lecturer.visible = view.lecturer
        if not view.lecturer:
            return
        tries = list(view.tries)
        self.chart.data = chart_data(tries, self.fronts)
        projector = self.projector.value
        self.table.content = class_table(tries, self.sort.value, projector)
        self.ranking.content = "**Ranking** (tries that meet the challenge)\n\n" + class_table(
            list(view.ranking), "P_used", projector
        )

    def _export(self) -> None:
        self._on_input()
        if self.feed is None:
            return
        answer = self.feed.request("GET", "/v1/class/tries.csv")
        if answer.status_code == 200:
            self._send_file("ddc-class-tries.csv", answer.content)
        else:
            self.status.content = f"**export refused:** {answer.status_code} {answer.text[:200]}"

    def _challenge(self, action: str) -> None:
        self._on_input()
        if self.feed is None:
            return
        if action == "Set":
            body = {
                "plant": self.plant.value,
                "e_max_mm": float(self.e_max.value),
                "whole_loop": self.whole.value,
            }
            answer = self.feed.request("PUT", "/v1/class/challenge", json=body)
        else:
            answer = self.feed.request("DELETE", "/v1/class/challenge")
        if answer.status_code >= 400:
            self.status.content = f"**challenge not set:** {answer.text[:300]}"
        self.feed.refresh_soon()
