"""The dashboard as a class uses it, in headless chromium (SwiftShader, no GPU).

Chromium's work grows with the pages open, the time each stays open and the frames a
second its session sends. So one page per controller shows both its layout and its
controls' names, one page every kind of typed value, and the tests whose subject does
not depend on the frame rate run their sessions at a low one (:func:`calm_dashboard`).
The export of a whole loop is among them: its rows are the simulation's recorded
samples, whatever the frames. The band test keeps the default rate: its subject is the
live chart as a class sees it drawn, band and sample marks against time, at the pace
users get. A page that only waits is minimized meanwhile (chromium draws no frames for
it).
"""

import functools
import io
import shutil
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest
from PIL import Image

pytestmark = pytest.mark.browser

playwright_api = pytest.importorskip("playwright.sync_api")
if shutil.which("chromium") is None:
    pytest.skip("chromium is not installed", allow_module_level=True)

from tests.support.dashboard_probe import (  # noqa: E402
    launch_chromium,
    minimize,
    newest_session,
    wait_until,
)
from tests.support.loopback import loopback  # noqa: E402
from tests.support.server_process import ServerProcess  # noqa: E402
from web.session import SessionOptions  # noqa: E402

# A frame period shorter than a session's lag cap (max_lag_s), so that a calm session
# still runs at the speed asked and is not shown as behind.
CALM = SessionOptions(frame_rate_hz=5.0)


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        b = launch_chromium(p)
        yield b
        b.close()


@pytest.fixture
def calm_dashboard(dashboard):
    """Like ``dashboard``, with sessions paced at :data:`CALM`: for tests whose subject
    does not depend on the frame rate, while chromium draws fewer frames."""
    return functools.partial(dashboard, options=CALM)


def open_page(browser, url, width=1366, height=768):
    page = browser.new_page(viewport={"width": width, "height": height}, accept_downloads=True)
    page.goto(url)
    page.get_by_text("in effect:").first.wait_for(timeout=60000)
    return page


def settle(page) -> None:
    """Let the page run what the last events scheduled: one animation frame, then a
    timeout (the page's own order of events, not a sleep).

    The number box's formatter moves the caret a moment after a focus or a deletion; keys
    typed before it has (a loaded machine delays frames) land left of the caret's new
    place: "1000" typed came out as "0001" once in a suite run beside a busy loop.
    """
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => setTimeout(r, 0)))")


def clear_and_type(page, box, text: str) -> None:
    """Focus the number box ``box``, delete its text and type ``text``, key by key."""
    box.click()
    settle(page)
    box.press("End")
    for _ in range(4):
        box.press("Backspace")
    settle(page)
    for key in text:
        box.press(key)


def input_of(page, handle):
    """The input element of the GUI element ``handle`` (found by its label's ``for``)."""
    from web.viser_private import element_uuid

    label = page.locator(f'label[for="{element_uuid(handle)}"]')
    return page.locator(".mantine-Flex-root", has=label).last.locator("input").first


def in_viewport(page, locator, height):
    box = locator.bounding_box()
    return box is not None and box["y"] >= 0 and box["y"] + box["height"] <= height


_NAMES = """() => {
  const shown = (e) => e.offsetParent !== null && e.getBoundingClientRect().height > 0;
  return {
    sliders: Array.from(document.querySelectorAll('[role="slider"]')).filter(shown)
      .map(e => [e.getAttribute('aria-label'), e.getAttribute('aria-valuetext')]),
    inputs: Array.from(document.querySelectorAll('input:not([type="hidden"])')).filter(shown)
      .map(e => e.getAttribute('aria-label') || (e.labels && e.labels.length ? 'label' : '')),
    buttons: Array.from(document.querySelectorAll('button')).filter(shown)
      .map(e => e.textContent.trim() || e.getAttribute('aria-label') || ''),
  };
}"""


_VISIBLE_CONTROLS = """() => Array.from(document.querySelectorAll(
    'label, input, [role="slider"], button, .mantine-Slider-root'))
  .filter(e => e.offsetParent !== null && e.getBoundingClientRect().height > 0
               && getComputedStyle(e).visibility !== 'hidden')
  .map(e => { const r = e.getBoundingClientRect();
              return [e.tagName, (e.innerText || '').slice(0, 30), r.top, r.bottom]; })"""


# Per controller: a query that opens it, the labels of its tuning controls, and sliders
# that must be named with their value and unit (W4 75 N/J has no slider position of its
# own: the slider shows the nearest).
_TUNE_PAGES = {
    "pid": ("preset=paper-pid", {"W4 slider", "W4 (N/J)"}, {("W4 slider", "79.43 N/J")}),
    "mpc1": (
        "controller=mpc1&w1=1e-5",
        {"W1 slider", "W1 (1/J)", "T_s (s)", "T_H (s)"},
        {("W1 slider", "0.00001 1/J")},
    ),
    "mpc2": (
        "controller=mpc2",
        {"delta (mm)", "T_s (s)", "T_H (s)"},
        {("delta (mm)", "3 mm"), ("T_s (s)", "0.1 s"), ("T_H (s)", "0.5 s")},
    ),
}


@pytest.mark.parametrize("controller", list(_TUNE_PAGES))
def test_every_tune_control_is_inside_1366x768_and_named_with_its_unit(
    browser, calm_dashboard, controller
):
    query, labels_expected, sliders_expected = _TUNE_PAGES[controller]
    d = calm_dashboard()
    page = open_page(browser, d.url + "/?" + query, 1366, 768)
    try:
        session = newest_session(d)
        kind = {"pid": "PID", "mpc1": "MPC1", "mpc2": "MPC2"}[controller]
        page.get_by_text(f"in effect: {kind}").first.wait_for(timeout=30000)
        wait_until(lambda: session.scene is not None, 60, "scene built")
        for text in ("e_rms", "in effect:", "tracking error e = x_ref - x", "Speed"):
            shown = page.get_by_text(text).first
            shown.wait_for(timeout=30000)  # the charts' notes come after the first readout
            # The panels settle as their charts arrive: the layout that stays must fit.
            wait_until(lambda s=shown: in_viewport(page, s, 768), 30, f"{text!r} inside 768 px")

        def inside():
            return all(0 <= c[2] and c[3] <= 768 for c in page.evaluate(_VISIBLE_CONTROLS))

        wait_until(inside, 30, "every control inside 768 px")
        controls = page.evaluate(_VISIBLE_CONTROLS)
        labels = {c[1] for c in controls if c[0] == "LABEL"}
        assert labels_expected | {"Run", "Speed", "Controller", "Plant", "Trajectory"} <= labels
        outside = [c for c in controls if c[2] < 0 or c[3] > 768]
        assert not outside, outside

        # Every slider is named with its value and unit, every box and icon button named.
        def named():
            found = page.evaluate(_NAMES)
            return sliders_expected <= {tuple(s) for s in found["sliders"]} and found

        wait_until(named, 30, "sliders named with their units")
        found = named()
        assert all(label and text for label, text in found["sliders"]), found["sliders"]
        assert all(found["inputs"]), found["inputs"]
        assert all(found["buttons"]), found["buttons"]
        # viser's software-WebGL toast is closed; the status line says it instead.
        page.get_by_text("software WebGL: the 3D view is updated once a second").first.wait_for(
            timeout=30000
        )
        wait_until(lambda: page.get_by_text("Software WebGL rendering detected").count() == 0)
    finally:
        page.close()


def test_in_a_900_px_iframe_the_whole_machine_stays_in_view(browser, calm_dashboard):
    d = calm_dashboard()
    page = browser.new_page(viewport={"width": 1000, "height": 900})
    try:
        page.set_content(
            f'<iframe src="{d.url}" style="width:900px;height:900px;border:0"></iframe>'
        )
        frame = page.frame_locator("iframe")
        frame.get_by_text("in effect:").first.wait_for(timeout=60000)
        for text in ("e_rms", "in effect:", "W4 (N/J)", "Speed"):
            box = frame.get_by_text(text).first.bounding_box()
            assert box is not None and box["y"] + box["height"] <= 900, text
        panel_left = frame.get_by_text("in effect:").first.bounding_box()["x"] - 12
        session = newest_session(d)
        wait_until(lambda: session.scene is not None, 60, "scene built")

        def spring_columns() -> np.ndarray:
            shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)
            spring = (np.abs(shot - np.array((200, 160, 40))).sum(axis=2) < 60)[:, :900]
            return np.nonzero(spring.any(axis=0))[0]

        # Software GL draws late: wait for the spring, then check that it ends (at the
        # wall) left of the panel, with room to spare, and that nothing is cut on the left.
        wait_until(lambda: spring_columns().size > 30, 60, "spring drawn")
        columns = spring_columns()
        assert columns.max() < panel_left - 20, (columns.max(), panel_left)
        shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)
        saturated = shot[:, : int(panel_left)].max(axis=2) - shot[:, : int(panel_left)].min(axis=2)
        drawn = np.nonzero((saturated > 80).any(axis=0))[0]
        assert drawn.min() > 5  # the pressure scale, leftmost, is inside the view
    finally:
        page.close()


def colour_pixels(png: bytes, rgb) -> int:
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    return int((np.abs(img - np.array(rgb)).sum(axis=2) < 60).sum())


def test_a_preset_url_opens_with_its_settings_and_the_band_follows_delta_per_time(
    browser, dashboard
):
    d = dashboard()
    page = open_page(browser, d.url + "/?preset=paper-mpc2&ts=0.2&speed=2x")
    try:
        session = newest_session(d)
        sim = session.simulation
        page.get_by_text("in effect: MPC2 delta 3 mm, T_s 0.2 s").first.wait_for(timeout=30000)
        assert sim.config.controller.delta_m == pytest.approx(3e-3)
        assert session.speed == 2.0
        page.get_by_text("keeps abs(e) < 3 mm at its samples").first.wait_for(timeout=30000)
        wait_until(lambda: sim.t_s > sim.spans[-1].start_s + 2.0, 120, "2 s of MPC2")
        # delta 3 -> 1 mm: the band is drawn at the delta of each time.
        session.controls.delta.value = 1.0
        page.get_by_text("in effect: MPC2 delta 1 mm").first.wait_for(timeout=30000)
        change = sim.spans[-1]
        wait_until(lambda: sim.t_s > change.start_s + 2.0, 120, "2 s after the change")
        wait_until(
            lambda: session.live.error.data[0][-1] > change.start_s + 1.5, 60, "chart redrawn"
        )
        t, e, upper, lower, beyond, samples = session.live.error.data
        mpc2_from = sim.spans[-2].start_s
        before = (t >= mpc2_from + 1e-9) & (t < change.start_s - 1e-9)
        after = t >= change.start_s + 1e-9
        assert before.sum() > 20 and after.sum() > 20
        assert set(upper[before].tolist()) == {3.0} and set(upper[after].tolist()) == {1.0}
        assert np.array_equal(lower[before | after], -upper[before | after])
        # The beyond-band trace is e where abs(e) > delta(t), and nothing elsewhere.
        outside = np.abs(e) > upper
        assert np.array_equal(np.isfinite(beyond), outside)
        assert np.array_equal(beyond[outside], e[outside])
        # Marks at the controller's samples, every T_s = 0.2 s from its start.
        marked = t[np.isfinite(samples)]
        phase = (marked - change.controller_t0_s) / 0.2
        assert len(marked) >= 10 and np.allclose(phase, np.round(phase), atol=0.06)
        # The chart is drawn with its NaN gaps: the e line (blue) and the band (red).
        chart = page.locator(".uplot canvas").first
        wait_until(lambda: colour_pixels(chart.screenshot(), (31, 119, 180)) > 100, 30, "e line")
        wait_until(lambda: colour_pixels(chart.screenshot(), (214, 39, 40)) > 20, 30, "band")
    finally:
        page.close()


def test_typed_values_apply_exactly_on_enter_or_blur_clamped_and_a_preset_keeps_the_plant(
    browser, calm_dashboard
):
    d = calm_dashboard()
    page = open_page(browser, d.url + "/?plant=hydraulic")
    try:
        session = newest_session(d)
        sim = session.simulation
        page.get_by_text("in effect: PID W4 0 N/J, hydraulic plant").first.wait_for(timeout=30000)
        # Type once the 3D scene is built (software GL stalls the page while it compiles
        # the scene's shaders, and keystrokes may then queue past the waits below).
        wait_until(lambda: session.scene is not None, what="scene built")
        # 75 typed in W4 applies 75 N/J exactly (the slider has no position there).
        box = input_of(page, session.controls.w4_box)
        assert box.input_value() == "0"
        clear_and_type(page, box, "75")
        box.press("Enter")
        page.get_by_text("in effect: PID W4 75 N/J, hydraulic plant").first.wait_for(timeout=30000)
        assert sim.config.controller.w4 == 75.0
        assert box.input_value() == "75"

        # A slider's box: a value out of range is clamped, with a message in its unit.
        session.controls.controller.value = "MPC2"
        page.get_by_text("in effect: MPC2").first.wait_for(timeout=30000)
        requests = sim.settings_version
        box = page.locator(".mantine-NumberInput-input").first
        clear_and_type(page, box, "1000")
        assert box.input_value() == "1000"
        box.press("Enter")
        page.get_by_text("delta: 1000 mm is outside 0.5..20 mm; set to 20 mm").first.wait_for(
            timeout=30000
        )
        page.get_by_text("in effect: MPC2 delta 20 mm").first.wait_for(timeout=30000)
        # Keystrokes alone applied nothing: the whole entry made one request, no 1, 10
        # or 100 mm before it (the page sends its messages in order).
        assert sim.settings_version == requests + 1
        # A value applies on blur too.
        clear_and_type(page, box, "7")
        page.get_by_text("Controller").first.click()
        page.get_by_text("in effect: MPC2 delta 7 mm").first.wait_for(timeout=30000)
        assert sim.settings_version == requests + 2

        # The paper's PID+FSA preset, from MPC2 on the hydraulic plant: W4 75 N/J exactly,
        # and the plant stays hydraulic.
        page.get_by_role("tab", name="Lab").click()
        input_of(page, session.lab.preset).click()
        page.get_by_role("option", name="PID+FSA, W4 = 75 N/J (paper, starred)").click()
        page.get_by_text("in effect: PID W4 75 N/J, hydraulic plant").first.wait_for(timeout=30000)
        page.get_by_text("plant and trajectory kept as they were").first.wait_for(timeout=30000)
        assert sim.config.plant.kind == "hydraulic"
    finally:
        page.close()


def test_export_downloads_a_csv_of_the_live_window_and_of_the_last_loop(browser, calm_dashboard):
    d = calm_dashboard()
    page = open_page(browser, d.url + "/?speed=4x")
    try:
        session = newest_session(d)
        wait_until(lambda: session.simulation.t_s > 1.0, what="running")
        page.get_by_role("tab", name="Lab").click()
        with page.expect_download(timeout=20000) as info:
            page.get_by_role("button", name="CSV").first.click()
        lines = open(info.value.path()).read().splitlines()
        settings = [line for line in lines if line.startswith("#")]
        assert "# controller: pid" in settings and "# w4_n_per_j: 0" in settings
        assert "# plant: ideal" in settings
        text = lines[len(settings) :]
        assert text[0].startswith("t_s,x_mm,x_ref_mm,e_mm,level,power_kw,energy_kj,p1_bar")
        assert len(text) > 20
        assert all(len(row.split(",")) == len(text[0].split(",")) for row in text[1:])
        # The whole last loop (0..38 s), once the trajectory has run through once.
        minimize(page)  # while it runs: nothing is read from the page meanwhile
        wait_until(lambda: session.simulation.t_s > 38.5, 180, "a whole loop run")
        minimize(page, False)
        with page.expect_download(timeout=20000) as info:
            page.get_by_role("button", name="CSV").nth(1).click()
        lines = open(info.value.path()).read().splitlines()
        rows = [line for line in lines if not line.startswith("#")][1:]
        times = [float(row.split(",")[0]) for row in rows]
        assert times[0] == pytest.approx(0.0, abs=0.03) and times[-1] == pytest.approx(
            38.0, abs=0.03
        )
        assert len(rows) == pytest.approx(38.0 / 0.02 + 1, abs=2)
    finally:
        page.close()


def test_a_keyless_session_cannot_submit_when_keys_are_configured(
    browser, calm_dashboard, tmp_path
):
    keys = tmp_path / "keys.txt"
    keys.write_text("student-key-0001\n")
    server = ServerProcess(tmp_path / "data", env={"DDC_API_KEYS": str(keys)})
    server.start(timeout_s=300)  # a first start compiles the numba kernels
    try:
        d = calm_dashboard(api_url=server.url, runs_period_s=0.5)
        page = open_page(browser, d.url)
        try:
            page.get_by_role("tab", name="Runs").click()
            page.get_by_text("enter your API key").first.wait_for(timeout=20000)
            page.get_by_role("button", name="Submit run").click()
            page.get_by_text("the job API needs a key").first.wait_for(timeout=10000)
            runs = loopback.get(
                f"{server.url}/v1/runs", headers={"Authorization": "Bearer student-key-0001"}
            ).json()
            assert runs["count"] == 0
            # The key box is a password field; a key entered is kept for the browser
            # session: a reload of the tab uses it again.
            session = newest_session(d)
            box = input_of(page, session.runs.key_box)
            wait_until(lambda: box.get_attribute("type") == "password", what="password box")
            box.fill("student-key-0001")
            box.press("Enter")
            page.get_by_text("key accepted (ending").first.wait_for(timeout=20000)
            page.reload()
            page.get_by_text("in effect:").first.wait_for(timeout=60000)
            wait_until(lambda: newest_session(d) is not session, 60, "new session")
            wait_until(lambda: newest_session(d).runs.key == "student-key-0001", 60, "key kept")
        finally:
            page.close()
    finally:
        server.stop()


class _ForeignPage(BaseHTTPRequestHandler):
    def do_GET(self):
        body = b"<html><body>another site</body></html>"
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


_OPEN_WS = """async (url) => await new Promise((done) => {
  const ws = new WebSocket(url, ["viser-v" + VERSION]);
  ws.onopen = () => { setTimeout(() => done("open:" + ws.readyState), 500); };
  ws.onclose = (e) => done("closed:" + e.code);
})"""


def test_a_websocket_from_a_foreign_origin_is_refused(browser, calm_dashboard):
    import viser

    d = calm_dashboard()
    foreign = ThreadingHTTPServer(("127.0.0.1", 0), _ForeignPage)
    threading.Thread(target=foreign.serve_forever, daemon=True).start()
    page = browser.new_page()
    try:
        script = _OPEN_WS.replace("VERSION", repr(viser.__version__))
        ws_url = f"ws://127.0.0.1:{d.port}"
        page.goto(f"http://127.0.0.1:{foreign.server_port}/")
        assert page.evaluate(script, ws_url) == "closed:1008"
        assert d.origin_policy.refused == 1 and not d.sessions
        page.goto(d.url)  # the dashboard's own page may connect
        assert page.evaluate(script, ws_url) == "open:1"
    finally:
        page.close()
        foreign.shutdown()


def test_the_idle_timeout_frees_a_slot_for_a_waiting_tab(browser, calm_dashboard):
    d = calm_dashboard(max_sessions=1, idle_timeout_s=3600.0)
    first = open_page(browser, d.url)
    session = newest_session(d)
    minimize(first)  # a tab left in the background: it sends no input
    second = browser.new_page()
    try:
        second.goto(d.url)
        # A second tab connects after its first WebGL frame: slow in software GL.
        second.get_by_text("Dashboard full").first.wait_for(timeout=90000)
        assert session.alive
        d.idle_timeout_s = 3.0  # read live: the first tab has been idle longer
        wait_until(lambda: not session.alive, timeout_s=30, what="idle session ended")
        d.idle_timeout_s = 3600.0  # so that the admitted tab is not idle at once
        minimize(first, False)
        first.get_by_text("Session ended").first.wait_for(timeout=30000)
        second.get_by_text("in effect:").first.wait_for(timeout=60000)
        assert len(d.sessions) == 1 and session not in d.sessions.values()
    finally:
        first.close()
        second.close()
