"""A class on one ``ddc serve`` in headless chromium: three students and a lecturer.

One real ``ddc serve`` subprocess (job API, SQLite, a key file with roles, and its
dashboard); one chromium, one browser context per person so they share nothing. Each
student opens the dashboard (low graphics, slow motion), pauses, chooses 4x and enters
their key; once all three are in, they play, each for one whole loop of the default
trajectory (a try, about 10 s at 4x), and each pauses as soon as the try is kept. The
lecturer's page shows all three on the chart (read from the websocket frames the page
receives) and in the table, beside the paper's stars and the project's fronts; projector
mode hides the names; the CSV export has exactly three rows, units in the header. A
reload keeps a student's try; a student's Class tab gives a rank under a challenge and
nobody's names. An open page costs chromium CPU even when paused: a page that waits is
minimized (chromium draws no frames for it; its websocket and scripts go on) and
restored before it is acted on, and each page is closed once nothing more is asked of it.

The default trajectory, not a shorter preset: switching trajectory restarts the loop, and
on a loaded machine the frame that sees the switch can come later than the tracker's
loop-start tolerance, which makes the first loop partial.
"""

from __future__ import annotations

import csv
import math
import re
import shutil

import numpy as np
import pytest
import zstandard

pytestmark = pytest.mark.browser

playwright_api = pytest.importorskip("playwright.sync_api")
if shutil.which("chromium") is None:
    pytest.skip("chromium is not installed", allow_module_level=True)

from tests.support.dashboard_probe import (  # noqa: E402
    decode_frame,
    launch_chromium,
    minimize,
    wait_until,
)
from tests.support.loopback import loopback  # noqa: E402
from tests.support.server_process import keyed_with_dashboard  # noqa: E402
from web.class_fronts import project_fronts  # noqa: E402
from web.class_panel import FAMILIES, STARS  # noqa: E402
from web.presets import DEFAULT_TRAJECTORY  # noqa: E402

STUDENTS = {"key-ada-0001": "Ada", "key-bo-0002": "Bo", "key-cy-0003": "Cy"}
LECTURER = "key-lee-0004"
TITLE = "class: energy against error"
# Every page opens in slow motion (from its first report on), so that no loop can end
# before its Pause lands, however busy the machine.
SLOW_PAGE = "/?graphics=low&speed=0.05x"


def _get(server, key, path):
    answer = loopback.get(f"{server.url}{path}", headers={"Authorization": f"Bearer {key}"})
    return answer.raise_for_status()


def _tries(server, key):
    """The tries the job API keeps for ``key``."""
    return _get(server, key, "/v1/tries").json()


def _input(page, label):
    """The input element of the GUI element labelled ``label``."""
    text = page.locator("label").filter(has_text=re.compile(f"^{re.escape(label)}$"))
    return page.locator(".mantine-Flex-root", has=text).last.locator("input").first


def _open(browser):
    context = browser.new_context(viewport={"width": 1366, "height": 768}, accept_downloads=True)
    page = context.new_page()
    return context, page


def _go(page, url):
    page.goto(url)
    page.get_by_text("in effect:").first.wait_for(timeout=120000)


def _use_key(page, key):
    page.get_by_role("tab", name="Runs").click()
    box = _input(page, "API key")
    box.fill(key)
    box.press("Enter")
    page.get_by_text("key accepted (ending").first.wait_for(timeout=30000)


def _press(page, button):
    """Press the Tune tab's ``button`` (Pause or Play) and wait until the other one shows."""
    other = {"Pause": "Play", "Play": "Pause"}[button]
    page.get_by_role("tab", name="Tune").click()
    page.get_by_role("button", name=button, exact=True).click()
    page.get_by_role("button", name=other, exact=True).wait_for(timeout=30000)


def _speed(page, speed):
    """Choose ``speed`` in the Speed dropdown (of the Tune tab, which the page shows)."""
    _input(page, "Speed").click()
    page.get_by_role("option", name=speed, exact=True).click()


def _row_shown(page, kept):
    """The student's Tries tab shows the kept try (its e_rms and P_used cells)."""
    page.get_by_role("tab", name="Tries").click()
    for text in (f"{kept['e_rms_mm']:.2f}", f"{kept['p_used_kw']:.2f}"):
        page.get_by_role("cell", name=text, exact=True).first.wait_for(timeout=30000)


class ChartWatch:
    """The class chart as one page's websocket frames carry it (its newest data)."""

    def __init__(self, page):
        self.uuid: str | None = None
        self.title = ""
        self.labels: list[str] = []
        self.data: list[np.ndarray] = []
        page.on("websocket", self._watch)

    def _watch(self, ws) -> None:
        zstd = zstandard.ZstdDecompressor()
        ws.on("framereceived", lambda raw: self._frame(raw, zstd))

    def _frame(self, raw, zstd) -> None:
        if isinstance(raw, str):
            return
        for m in decode_frame(raw, zstd):
            props = m.get("props") or {}
            if m.get("type") == "GuiUplotMessage" and str(props.get("title")).startswith(TITLE):
                self.uuid, self.title = m["uuid"], props["title"]
                self.labels = [s.get("label", "") for s in props["series"]]
                self.data = list(props["data"])
            elif m.get("type") == "GuiUpdateMessage" and m.get("uuid") == self.uuid:
                if "data" in m["updates"]:
                    self.data = list(m["updates"]["data"])

    def points(self, series: int) -> list[tuple[float, float]]:
        """The (x, y) points of one series (its finite entries)."""
        if not self.data:
            return []
        x, y = np.asarray(self.data[0]), np.asarray(self.data[series])
        return sorted(zip(x[np.isfinite(y)].tolist(), y[np.isfinite(y)].tolist(), strict=True))


def test_three_students_and_a_lecturer_on_one_ddc_serve(tmp_path):
    lines = [f"{k} student {name}" for k, name in STUDENTS.items()]
    keys = "\n".join([*lines, f"{LECTURER} lecturer Lee"]) + "\n"
    server, port = keyed_with_dashboard(tmp_path, keys)
    server.start(timeout_s=300)  # a first start compiles the numba kernels
    dashboard = f"http://127.0.0.1:{port}"
    try:
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            try:
                _class(browser, server, dashboard)
            finally:
                browser.close()
    finally:
        server.stop()


def _class(browser, server, dashboard):
    lee_context, lee = _open(browser)
    chart = ChartWatch(lee)
    _go(lee, dashboard + SLOW_PAGE)
    _press(lee, "Pause")  # the projector's page tunes nothing: it keeps no tries of its own
    _use_key(lee, LECTURER)
    lee.get_by_role("tab", name="Class").click()
    lee.get_by_text("no tries in the class yet").first.wait_for(timeout=30000)
    minimize(lee)  # until the students' tries are in: its frames are read off the wire
    students = {}
    for key in STUDENTS:  # the class arrives; each page waits, paused, for the others
        context, page = _open(browser)
        _go(page, dashboard + SLOW_PAGE)
        _press(page, "Pause")
        _speed(page, "4x")  # for when it plays: a loop of 38 s in about 10 s
        _use_key(page, key)
        minimize(page)  # while the others arrive
        students[key] = (context, page)
    here = list(STUDENTS)

    def pause_each_on_its_try() -> bool:
        """One whole loop from the page's start, then the dashboard keeps the try: press
        that page's Pause at once (not waiting on a busy page's animation frames, as
        an ordinary click does), so that no further loop makes another."""
        for key in [k for k in here if _tries(server, k)]:
            page = students[key][1]
            minimize(page, False)
            page.get_by_role("button", name="Pause", exact=True).click(force=True)
            here.remove(key)
        return not here

    for _, page in students.values():  # the students play, their windows in the background
        minimize(page, False)
        _press(page, "Play")  # at the speed chosen
        minimize(page)
        pause_each_on_its_try()  # a page that ended its loop does not wait for the others
    wait_until(pause_each_on_its_try, 240, "each student's try", interval_s=0.1)
    minimize(lee, False)
    kept = {}
    for key, name in STUDENTS.items():
        context, page = students[key]
        page.get_by_role("button", name="Play", exact=True).wait_for(timeout=30000)  # paused
        tries = _tries(server, key)
        assert len(tries) == 1, tries
        kept[key] = tries[0]
        assert kept[key]["whole_loop"], kept[key]
        assert kept[key]["settings"]["controller"] == "PID+FSA"
        assert kept[key]["settings"]["trajectory"] == DEFAULT_TRAJECTORY
        _row_shown(page, kept[key])
        # The lecturer's table has it within a few seconds (a generous liveness bound).
        lee.get_by_role("cell", name=name, exact=True).first.wait_for(timeout=30000)
        if name == "Bo":
            context.close()  # Bo leaves: nothing more is asked of his page
    # Under a challenge all three meet, Cy's Class tab gives a rank and nobody's names.
    lecturer = {"Authorization": f"Bearer {LECTURER}"}
    challenge = {"plant": kept["key-cy-0003"]["settings"]["plant"], "e_max_mm": 1000.0}
    answer = loopback.put(f"{server.url}/v1/class/challenge", json=challenge, headers=lecturer)
    answer.raise_for_status()
    cy_context, cy = students["key-cy-0003"]
    cy.get_by_role("tab", name="Class").click()
    cy.get_by_text("3 tries meet it").first.wait_for(timeout=30000)
    cy.get_by_text("your rank: ").first.wait_for(timeout=30000)
    assert not cy.get_by_role("button", name="Export class CSV").is_visible()
    for other in ("Ada", "Bo"):
        assert cy.get_by_text(other, exact=True).count() == 0
    assert not cy.get_by_role("cell").count()
    cy_context.close()  # Cy leaves
    ada_context, ada = students["key-ada-0001"]
    ada.reload()  # the key is kept for this browser session, the try by the API
    ada.get_by_text("in effect:").first.wait_for(timeout=120000)
    _press(ada, "Pause")
    ada.get_by_role("tab", name="Runs").click()
    ada.get_by_text("key accepted (ending").first.wait_for(timeout=30000)
    _row_shown(ada, kept["key-ada-0001"])
    ada_context.close()  # the last student leaves: no further try is kept

    # The lecturer's chart carries all three, beside the paper's stars and our fronts.
    expected = sorted((t["e_rms_mm"], t["p_used_kw"]) for t in kept.values())
    pid = 1 + FAMILIES.index("PID+FSA")
    assert len(_get(server, LECTURER, "/v1/class/tries").json()) == 3
    wait_until(lambda: len(chart.points(pid)) == 3, 30, "three tries on the lecturer's chart")
    for (x, y), (ex, ey) in zip(chart.points(pid), expected, strict=True):
        assert math.isclose(x, ex, rel_tol=1e-9) and math.isclose(y, ey, rel_tol=1e-9)
    assert chart.points(len(FAMILIES) + 1) == sorted(STARS)
    fronts = project_fronts()
    for i, family in enumerate(FAMILIES):
        assert chart.points(len(FAMILIES) + 2 + i) == sorted(fronts[family])
        assert chart.labels[len(FAMILIES) + 2 + i] == f"{family} project front (kW)"
    assert "hydraulic plant, default model" in chart.title

    # Projector mode hides the names; the CSV is the class, units in its header.
    _input(lee, "Projector mode (hide names)").check()
    wait_until(
        lambda: lee.get_by_role("cell", name="Ada", exact=True).count() == 0, 30, "names hidden"
    )
    cells = lee.get_by_role("cell").all_inner_texts()
    assert not set(STUDENTS.values()) & set(cells)
    assert {f"{t['p_used_kw']:.3f}" for t in kept.values()} <= set(cells)
    with lee.expect_download(timeout=30000) as info:
        lee.get_by_role("button", name="Export class CSV").click()
    with open(info.value.path(), newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    assert {"e_rms_mm", "e_max_mm", "p_used_kw", "w4_n_per_j"} <= set(rows[0])
    assert sorted(r["student"] for r in rows) == sorted(STUDENTS.values())
    lee_context.close()
