"""Sessions on a real viser server (free port), driven by headless protocol clients."""

import threading
import time

import numpy as np
import pytest

from ddc_core.controllers import Mpc
from tests.support.dashboard_probe import ProbeClient, newest_session, wait_until
from web.geometry import framed_camera, pressure_rgb, valve_rgb
from web.session import CAMERA_LOOK_AT, CAMERA_POSITION, PANEL_WIDTH_PX, machine_x_range_m


class SceneRecorder:
    """Keeps the last position, visibility and property values the server sent per
    scene node."""

    def __init__(self):
        self.lock = threading.Lock()
        self.position = {}
        self.visible = {}
        self.props = {}

    def __call__(self, message, _received):
        name = message.get("name")
        kind = message.get("type")
        with self.lock:
            if kind == "SetPositionMessage":
                self.position[name] = tuple(message["position"])
            elif kind == "SceneNodeUpdateMessage":
                self.props.setdefault(name, {}).update(message["updates"])
            elif kind == "SetSceneNodeVisibilityMessage":
                self.visible[name] = message["visible"]


def connect(d, **kwargs):
    probe = ProbeClient(f"ws://127.0.0.1:{d.port}", **kwargs)
    probe.wait_for_gui("Submit run")
    return probe


def test_each_client_gets_its_own_independent_session(dashboard):
    d = dashboard()
    a, b = connect(d), connect(d)
    try:
        wait_until(lambda: len(d.sessions) == 2, what="two sessions")
        sa, sb = (d.sessions[k] for k in sorted(d.sessions))
        assert sa.simulation is not sb.simulation
        a.set_value("W4 slider", 2.0)
        wait_until(lambda: sa.simulation.controller.w4 == pytest.approx(100.0), what="W4")
        b.set_value("Plant", "hydraulic")
        wait_until(lambda: sb.simulation.plant.kind == "hydraulic", what="plant")
        assert sb.simulation.controller.w4 == 0.0
        assert sa.simulation.plant.kind == "ideal"
        # Each tab's readout shows its own settings.
        assert "W4 100 N/J" in a.wait_for_markdown("in effect")
        assert "hydraulic plant" in b.wait_for_markdown("hydraulic plant")
        assert a.markdown_containing("hydraulic plant") is None
    finally:
        a.close()
        b.close()


def test_a_full_dashboard_makes_tabs_wait_and_admits_them_when_a_slot_frees(dashboard):
    d = dashboard(max_sessions=2)
    a, b = connect(d), connect(d)
    wait_until(lambda: len(d.sessions) == 2, what="two sessions")
    c = ProbeClient(f"ws://127.0.0.1:{d.port}")
    e = ProbeClient(f"ws://127.0.0.1:{d.port}")
    try:
        assert "All 2 live sessions are in use" in c.wait_for_markdown("Dashboard full")
        e.wait_for_markdown("Dashboard full")
        assert len(d.sessions) == 2 and len(d.rejected) == 2
        first = d.sessions[min(d.sessions)]
        a.close()
        # The oldest waiting tab takes the freed slot by itself, without a reload.
        c.wait_for_gui("Submit run")
        wait_until(lambda: not first.alive and len(d.sessions) == 2, what="c admitted")
        assert d.rejected == {max(d.rejected)} and len(d.rejected) == 1
        e.close()
        wait_until(lambda: not d.rejected, what="waiting client gone")
    finally:
        b.close()
        c.close()
        e.close()


class FakeClock:
    """A clock the test moves by hand (the idle timeout reads it)."""

    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


def test_an_idle_session_ends_and_frees_its_slot(dashboard):
    clock = FakeClock()
    d = dashboard(max_sessions=1, idle_timeout_s=60.0, clock=clock)
    a = connect(d)
    b = ProbeClient(f"ws://127.0.0.1:{d.port}")
    try:
        b.wait_for_markdown("Dashboard full")
        session_a = next(iter(d.sessions.values()))
        # Input keeps a session alive past the timeout: 3 x 40 s, input after each...
        for k in range(3):
            clock.now += 40.0
            a.set_value("W4 slider", 1.0 + k)
            wait_until(lambda: session_a.last_input == clock.now, what="input noted")
            checks = d.idle_checks
            wait_until(lambda c=checks: d.idle_checks >= c + 2, what="idle sessions looked for")
            assert session_a.alive and d.sessions == {min(d.sessions): session_a}
        # ...without input for longer than 60 s it ends, says so, and the waiting tab
        # gets the slot.
        clock.now += 61.0
        assert "No input for 1 min" in a.wait_for_markdown("Session ended", timeout_s=60)
        b.wait_for_gui("Submit run", timeout_s=60)
        wait_until(
            lambda: len(d.sessions) == 1 and session_a not in d.sessions.values(), what="b admitted"
        )
        assert not session_a.alive
    finally:
        a.close()
        b.close()


def test_scene_shows_the_simulation_state(dashboard):
    d = dashboard()
    recorder = SceneRecorder()
    probe = connect(d, on_message=recorder)
    try:
        session = newest_session(d)
        probe.report_page("ANGLE (NVIDIA GeForce)")  # a browser with a GPU
        wait_until(lambda: session.simulation.t_s > 2.5, what="t > 2.5 s")
        probe.set_value("Run", "Pause")
        wait_until(lambda: not session.playing, what="pause")
        time.sleep(0.3)  # frames after the pause show the held state
        frame = session.simulation.frame()
        lay = session.scene.layout
        with recorder.lock:
            moving = recorder.position["/ddc/moving"]
            props = {k: dict(v) for k, v in recorder.props.items()}
        assert moving[0] == pytest.approx(lay.display_x(frame.x_m), abs=1e-5)
        assert moving[0] != 0.0  # the piston did move
        _, lengths = lay.chamber_extents(lay.display_x(frame.x_m))
        colors = pressure_rgb(frame.pressures_pa, 20e5, 180e5)  # the 20..180 bar lines
        valves = valve_rgb(frame.valve_openings)
        for i in range(3):
            # The chamber's unit box sits at its cap and is scaled to its length.
            assert props[f"/ddc/chamber_{i + 1}"]["scale"][0] == pytest.approx(lengths[i], abs=1e-5)
            shown = props[f"/ddc/chamber_{i + 1}"]["color"]
            assert tuple(shown) == tuple(int(c) for c in colors[i])
            for j in range(3):
                shown = props.get(f"/ddc/valve_{i + 1}_{j + 1}", {}).get("color", (90, 90, 90))
                assert tuple(shown) == tuple(int(c) for c in valves[i, j])
        # Exactly one valve per chamber is open (green).
        assert (valves[:, :, 1] > 150).sum(axis=1).tolist() == [1, 1, 1]
        assert "level" in session.scene.level_label.text
    finally:
        probe.close()


def test_a_tab_gets_its_panel_at_the_handshake_and_its_scene_after_its_report(dashboard):
    d = dashboard()
    recorder = SceneRecorder()
    # A browser whose 3D view has not drawn yet sends no camera message.
    probe = ProbeClient(f"ws://127.0.0.1:{d.port}", on_message=recorder, send_camera=False)
    try:
        probe.wait_for_gui("Submit run", timeout_s=10)
        probe.wait_for_markdown("in effect:", timeout_s=10)
        session = newest_session(d)
        assert session.scene is None  # no 3D scene before the page's report
        probe.report_page("Google SwiftShader")
        wait_until(lambda: session.scene is not None, 5, "scene built after the report")
        assert session.low_graphics
        probe.wait_for_markdown(
            "low graphics (software WebGL): the 3D view is updated once a second"
        )
        wait_until(lambda: "/ddc/moving" in recorder.position, 5, "the scene sent")
    finally:
        probe.close()


def test_a_tab_connected_at_the_handshake_gets_its_camera_on_the_scene(dashboard):
    # The browser's camera starts at the server's initial camera; the session frames
    # the scene for the page's width. Both sent values must be the ones asked for,
    # though viser's camera state is the handshake's stand-in until the browser reports.
    d = dashboard()
    sent = {}

    def record(message, _received):
        if message.get("type") in (
            "SetCameraPositionMessage",
            "SetCameraLookAtMessage",
        ) and not message.get("initial"):
            sent[message["type"]] = message.get("position", message.get("look_at"))

    probe = ProbeClient(f"ws://127.0.0.1:{d.port}", on_message=record, send_camera=False)
    try:
        probe.wait_for_gui("Submit run", timeout_s=10)
        probe.report_page("Google SwiftShader", width=720)  # narrow: the camera backs off
        wait_until(lambda: len(sent) == 2, 5, "camera position and look-at sent")
        look_at = np.array(sent["SetCameraLookAtMessage"])
        position = np.array(sent["SetCameraPositionMessage"])
        session = newest_session(d)
        expected = framed_camera(
            CAMERA_LOOK_AT,
            CAMERA_POSITION - CAMERA_LOOK_AT,
            machine_x_range_m(session.simulation.config.system),
            720,
            768,
            float(d.server.initial_camera.fov),
            PANEL_WIDTH_PX,
        )
        assert position == pytest.approx(expected[0]) and look_at == pytest.approx(expected[1])
        # The camera looks the same way, from further back than at 1366 px.
        direction = (position - look_at) / np.linalg.norm(position - look_at)
        default = CAMERA_POSITION - CAMERA_LOOK_AT
        assert direction == pytest.approx(default / np.linalg.norm(default))
        assert np.linalg.norm(position - look_at) > np.linalg.norm(default)
    finally:
        probe.close()


def test_low_graphics_sends_the_scene_less_often_and_hides_the_grid(dashboard):
    d = dashboard()
    recorders = {"SwiftShader": SceneRecorder(), "ANGLE (NVIDIA GeForce)": SceneRecorder()}
    probes = {r: connect(d, on_message=rec) for r, rec in recorders.items()}
    try:
        wait_until(lambda: len(d.sessions) == 2, what="two sessions")
        for renderer, probe in probes.items():
            probe.report_page(renderer)
        by_renderer = {}
        wait_until(
            lambda: all(s.scene is not None for s in d.sessions.values()), 60, "scenes built"
        )
        for s in d.sessions.values():
            by_renderer[s.renderer] = s
        low, full = by_renderer["SwiftShader"], by_renderer["ANGLE (NVIDIA GeForce)"]
        assert low.low_graphics and not full.low_graphics
        # Counted in frames, not seconds: the scene goes with every 30th frame in low
        # graphics, with every frame in full graphics.
        before = {s.renderer: (s.frames_sent, s.scene.updates) for s in (low, full)}
        wait_until(
            lambda: all(s.frames_sent >= before[s.renderer][0] + 90 for s in (low, full)),
            120,
            "90 more frames of each",
        )
        counts = {
            s.renderer: (
                s.scene.updates - before[s.renderer][1],
                s.frames_sent - before[s.renderer][0],
            )
            for s in (low, full)
        }
        low_n, low_frames = counts["SwiftShader"]
        full_n, full_frames = counts["ANGLE (NVIDIA GeForce)"]
        assert low_frames // 30 - 1 <= low_n <= low_frames // 30 + 1
        assert full_frames - 1 <= full_n <= full_frames + 1
        with recorders["SwiftShader"].lock, recorders["ANGLE (NVIDIA GeForce)"].lock:
            assert recorders["SwiftShader"].visible.get("/grid") in (None, False)
            assert recorders["ANGLE (NVIDIA GeForce)"].visible.get("/grid") is True
    finally:
        for probe in probes.values():
            probe.close()


def test_without_an_api_the_runs_panel_says_so(dashboard):
    d = dashboard(api_url=None)
    probe = connect(d)
    try:
        assert "Job API not connected" in probe.wait_for_markdown("not connected")
        session = newest_session(d)
        assert session.runs.submit.disabled
    finally:
        probe.close()


def test_settings_reach_the_screen_and_latency_is_recorded(dashboard):
    d = dashboard()
    probe = connect(d)
    try:
        session = newest_session(d)
        probe.set_value("W4 slider", 1.0)
        probe.wait_for_markdown("W4 10 N/J")
        wait_until(lambda: len(session.latencies_s) >= 1, what="latency")
        assert session.latencies_s[-1] > 0
        assert np.isfinite(session.achieved_speed)
    finally:
        probe.close()


def test_mpc_controls_reach_the_session_controller(dashboard):
    d = dashboard()
    probe = connect(d)
    try:
        sim = newest_session(d).simulation
        probe.set_value("Controller", "MPC1")
        wait_until(lambda: isinstance(sim.controller, Mpc), what="MPC1 built")
        mpc = sim.controller
        probe.set_value("W1 slider", -3.0)
        wait_until(lambda: mpc.config.w1 == pytest.approx(1e-3), what="W1 live")
        assert sim.controller is mpc  # updated, not rebuilt
        probe.set_value("T_s (s)", 0.05)
        wait_until(lambda: sim.controller.sample_time_s == 0.05, what="T_s rebuild")
        assert sim.controller is not mpc and sim.config.controller.w1 == pytest.approx(1e-3)
        assert "T_s 0.05 s" in probe.wait_for_markdown("T_s 0.05 s")
    finally:
        probe.close()


def test_a_typed_weight_applies_exactly_in_its_unit(dashboard):
    d = dashboard()
    probe = connect(d)
    try:
        session = newest_session(d)
        probe.set_value("W4 (N/J)", "75")
        wait_until(lambda: session.simulation.controller.w4 == 75.0, what="W4 = 75 N/J")
        assert "W4 75 N/J" in probe.wait_for_markdown("W4 75 N/J")
        assert session.controls.w4.value == pytest.approx(1.9)  # the slider: nearest position
        probe.set_value("W4 (N/J)", "2e5")
        probe.wait_for_markdown("2e5 N/J is not 0 or within 0.1..1e4 N/J; set to 1e4 N/J")
        wait_until(lambda: session.simulation.controller.w4 == 1e4, what="W4 clamped")
        probe.set_value("W4 (N/J)", "0")
        wait_until(lambda: session.simulation.controller.w4 == 0.0, what="W4 = 0")
        assert session.controls.w4_box.value == "0"
    finally:
        probe.close()


def test_a_preset_keeps_the_plant_and_a_whole_preset_sets_it(dashboard):
    d = dashboard()
    probe = connect(d)
    try:
        sim = newest_session(d).simulation
        probe.set_value("Plant", "hydraulic")
        wait_until(lambda: sim.plant.kind == "hydraulic", what="hydraulic plant")
        title = "PID+FSA, W4 = 75 N/J (paper, starred)"
        probe.set_value("Preset", title)
        wait_until(lambda: sim.config.controller.w4 == 75.0, what="preset W4")
        assert sim.plant.kind == "hydraulic"
        probe.wait_for_markdown("plant and trajectory kept")
        probe.set_value("Whole preset", title)
        wait_until(lambda: sim.plant.kind == "ideal", what="whole preset's plant")
        assert sim.config.controller.w4 == 75.0
    finally:
        probe.close()


def test_a_session_keeps_no_record_per_settings_change(dashboard):
    d = dashboard()
    probe = connect(d)
    try:
        session = newest_session(d)
        for k in range(40):
            probe.set_value("W4 slider", round(0.1 * (k % 30), 1))
        wait_until(
            lambda: session.simulation.config.controller.w4 == pytest.approx(10**0.9),
            what="the last slider position in effect",
        )
        probe.set_value("W4 (N/J)", "180")
        wait_until(lambda: session.simulation.config.controller.w4 == 180.0, what="W4 180")
        wait_until(lambda: len(session._values_of) == 1, what="old settings dropped")
        assert session._values_of[max(session._values_of)].w4 == 180.0
    finally:
        probe.close()
