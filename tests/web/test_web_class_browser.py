"""The lecturer's Class tab in headless chromium: three students' tries (headless
websocket tabs, each with its own key) arrive on the lecturer's chart and table; the
projector mode hides the names; the CSV export has one row per try, units in the header.
A real job API (uvicorn, SQLite, keys with roles) behind a real dashboard."""

from __future__ import annotations

import csv
import shutil

import httpx
import numpy as np
import pytest

pytestmark = pytest.mark.browser

playwright_api = pytest.importorskip("playwright.sync_api")
if shutil.which("chromium") is None:
    pytest.skip("chromium is not installed", allow_module_level=True)

from tests.support.dashboard_probe import launch_chromium, wait_until  # noqa: E402
from tests.support.server_process import ServerProcess  # noqa: E402
from tests.web.test_web_classroom import input_of, open_page  # noqa: E402
from tests.web.test_web_saved_tries import _finish_a_try, _tab  # noqa: E402

STUDENTS = {"key-ada-0001": "Ada", "key-bo-0002": "Bo", "key-cy-0003": "Cy"}
LECTURER = "key-lee-0004"


def _class_tries(server):
    headers = {"Authorization": f"Bearer {LECTURER}"}
    return httpx.get(f"{server.url}/v1/class/tries", headers=headers).raise_for_status().json()


def test_the_lecturer_sees_three_students_tries(dashboard, tmp_path):
    keys = tmp_path / "keys.txt"
    lines = [f"{k} student {name}" for k, name in STUDENTS.items()]
    keys.write_text("\n".join([*lines, f"{LECTURER} lecturer Lee"]) + "\n")
    server = ServerProcess(tmp_path / "data", env={"DDC_API_KEYS": str(keys)})
    server.start(timeout_s=300)
    tabs = []
    try:
        d = dashboard(api_url=server.url, runs_period_s=0.5)
        ws = d.url.replace("http://", "ws://")
        port = int(ws.rsplit(":", 1)[1].strip("/"))
        for key in STUDENTS:
            tabs.append(_tab(port, key))
            _finish_a_try(tabs[-1], server, key)
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            page = open_page(browser, d.url)
            try:
                wait_until(lambda: len(d.sessions) == len(STUDENTS) + 1, what="lecturer tab")
                session = d.sessions[max(d.sessions)]
                page.get_by_role("tab", name="Runs").click()
                box = input_of(page, session.runs.key_box)
                box.fill(LECTURER)
                box.press("Enter")
                page.get_by_text("key accepted (ending").first.wait_for(timeout=20000)
                page.get_by_role("tab", name="Class").click()
                for name in STUDENTS.values():  # within a few seconds of the key
                    page.get_by_role("cell", name=name, exact=True).first.wait_for(timeout=10000)
                tries = _class_tries(server)
                chart = session.class_panel.chart.data
                pid, stars = chart[1], chart[-1]  # the students tune PID+FSA here
                assert np.count_nonzero(np.isfinite(pid)) >= len(STUDENTS) and len(tries) >= 3
                assert np.count_nonzero(np.isfinite(stars)) == 3  # the paper's starred points
                input_of(page, session.class_panel.projector).check()
                wait_until(
                    lambda: page.get_by_role("cell", name="Ada", exact=True).count() == 0,
                    what="names hidden",
                )
                shown = page.get_by_role("cell").all_inner_texts()
                assert not set(STUDENTS.values()) & set(shown)
                with page.expect_download(timeout=20000) as info:
                    page.get_by_role("button", name="Export class CSV").click()
                rows = list(csv.DictReader(open(info.value.path())))
                assert {"e_rms_mm", "e_max_mm", "p_used_kw", "w4_n_per_j"} <= set(rows[0])
                assert len(rows) == len(_class_tries(server)) >= 3
                assert {r["student"] for r in rows} == set(STUDENTS.values())
            finally:
                page.close()
                browser.close()
    finally:
        for tab in tabs:
            tab.close()
        server.stop()
