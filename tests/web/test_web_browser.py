"""The dashboard in a real browser: Debian's chromium, headless, through Playwright."""

import io
import shutil

import numpy as np
import pytest

pytestmark = pytest.mark.browser

playwright_api = pytest.importorskip("playwright.sync_api")
if shutil.which("chromium") is None:
    pytest.skip("chromium is not installed", allow_module_level=True)

from tests.support.dashboard_probe import launch_chromium, wait_until  # noqa: E402
from web.app import Dashboard  # noqa: E402


def open_tab(context, dashboard, expected_sessions):
    page = context.new_page()
    page.goto(dashboard.url)
    page.wait_for_selector("canvas", timeout=30000)
    # viser counts a client as connected after its first camera message, not on load.
    wait_until(lambda: len(dashboard.sessions) == expected_sessions, what="session")
    page.get_by_text("W4 (N/J)").first.wait_for(timeout=30000)
    return page


def pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


def test_dashboard_renders_tunes_and_keeps_tabs_apart(tmp_path):
    dashboard = Dashboard("127.0.0.1", 0)
    try:
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            context = browser.new_context(viewport={"width": 1000, "height": 700})
            first = open_tab(context, dashboard, 1)
            session_1 = dashboard.sessions[max(dashboard.sessions)]
            wait_until(lambda: session_1.simulation.t_s > 1.0, what="simulation running")

            # The 3D view is drawn: the canvas area is far from one flat colour.
            box = first.locator("canvas").first.bounding_box()

            def drawn() -> bool:
                img = pixels(first.screenshot(path=str(tmp_path / "dashboard.png")))
                canvas = img[
                    int(box["y"]) : int(box["y"] + box["height"]),
                    int(box["x"]) : int(box["x"] + box["width"]),
                ]
                return canvas.std() > 10 and len(np.unique(canvas.reshape(-1, 3)[::7], axis=0)) > 50

            wait_until(drawn, 60, "the 3D view drawn")
            img = pixels((tmp_path / "dashboard.png").read_bytes())
            # ...and it changes as the simulation moves the piston.
            wait_until(
                lambda: np.abs(pixels(first.screenshot()) - img).mean() > 0.05, 30, "view moving"
            )

            # Move the W4 slider with the keyboard, as a user would: End puts it at
            # its top, 10 ** 4 N/J. (W1 is the MPC1 slider; MPC is not merged yet, so
            # the live PID+FSA weight is the one the running controller can take.)
            slider = first.locator('[role="slider"][aria-valuemin="-1"][aria-valuemax="4"]')
            slider.evaluate("el => el.focus()")
            first.keyboard.press("End")
            wait_until(
                lambda: session_1.simulation.controller.w4 == pytest.approx(1e4),
                what="W4 = 1e4 in the session's controller",
            )
            first.get_by_text("W4 1e4 N/J").first.wait_for(timeout=10000)

            # A second tab is its own session with its own controller and clock.
            second = open_tab(context, dashboard, 2)
            session_2 = dashboard.sessions[max(dashboard.sessions)]
            assert session_2 is not session_1
            assert session_2.simulation.controller is not session_1.simulation.controller
            assert session_2.simulation.controller.w4 == 0.0
            second.get_by_text("W4 0 N/J").first.wait_for(timeout=10000)
            assert session_1.simulation.controller.w4 == pytest.approx(1e4)
            assert session_2.simulation.t_s < session_1.simulation.t_s

            # Closing a tab ends its session; the other one runs on.
            first.close()
            wait_until(
                lambda: list(dashboard.sessions.values()) == [session_2], what="first session ended"
            )
            wait_until(lambda: not session_1.alive, what="first session thread ended")
            t = session_2.simulation.t_s
            wait_until(lambda: session_2.simulation.t_s > t + 0.3, what="second runs on")
            browser.close()
    finally:
        dashboard.stop()
