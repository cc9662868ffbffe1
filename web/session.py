"""One browser tab's dashboard: its own simulation, scene and GUI, and the thread that
paces them.

The thread runs at ``frame_rate_hz`` (30 by default): each tick it advances the
simulation by one frame of wall time x speed (spending at most half a frame on it),
then sends one batched update (``client.atomic()``) of the readouts and, every
``scene_every`` ticks (``low_scene_every`` in low-graphics mode), the scene; the
charts are redrawn every ``plot_every`` ticks. The 3D scene itself is built once the
page has reported how it draws (see ``_SCENE_AFTER_REPORT_S``). Paused, "Step"
advances one controller sample. A tick that comes late is made up for (up to three
frames), so that the rate holds at 30/s on a loaded machine. When the simulation
cannot keep up, the debt is capped at ``max_lag_s`` of wall time (so it never runs
away) and the panel says it is behind.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser
from pydantic import ValidationError

from ddc_core.config import SimulationConfig, SystemConfig
from ddc_core.errors import format_validation_error

from .bridge import ClientBridge
from .class_panel import ClassFeed, ClassPanel
from .controls import ControlValues, config_from_controls
from .export import last_loop, recent, trials_csv, trials_json, window_csv, window_json
from .geometry import CylinderLayout, framed_camera
from .lab import LabPreset, settings_from_url
from .lab_panel import LabPanel, TriesPanel
from .live import ControllerFactory, LiveSimulation
from .panels import ControlPanel
from .readouts import LivePanel, PlotsPanel
from .runs import RunsClient, RunsPoller
from .runs_panel import RunsPanel
from .saved_tries import SavedTries
from .scene import DdcScene
from .trials import TrialTracker
from .viser_private import element_uuid

__all__ = [
    "DashboardSession",
    "SessionOptions",
    "CAMERA_POSITION",
    "CAMERA_LOOK_AT",
    "PANEL_WIDTH_PX",
    "TAB_ICONS",
    "machine_x_range_m",
]

log = logging.getLogger(__name__)
# A late frame is made up for by sending the next ones at once, up to this many.
_CATCH_UP_FRAMES = 3
# The default camera, and the scene width (px) it frames; narrower views back off.
CAMERA_POSITION = np.array((0.84, -1.6, 0.55))
CAMERA_LOOK_AT = np.array((0.84, 0.0, -0.1))
# The panel's tabs and their icons (viser reads each icon from a zip file the first
# time: ``web.app.warm_up`` does that before the first session).
TAB_ICONS = (
    ("Tune", viser.Icon.ADJUSTMENTS),
    ("Plots", viser.Icon.CHART_LINE),
    ("Tries", viser.Icon.LIST),
    ("Runs", viser.Icon.SEND),
    ("Lab", viser.Icon.INFO_CIRCLE),
    ("Class", viser.Icon.USERS),
)
PANEL_WIDTH_PX = 420.0
# The charts show the last CHART_WINDOW_S; the session keeps KEPT_WINDOW_S of samples,
# enough for one whole loop of every trajectory preset (38 s at most) to export.
CHART_WINDOW_S = 10.0
KEPT_WINDOW_S = 60.0
# How far the drawn machine reaches beyond the cylinder's left cap (pressure scale and
# line labels) and beyond the wall (its thickness), m.
_SCALE_MARGIN_M = 0.55
_WALL_MARGIN_M = 0.08
# The 3D scene is built once the page has reported its renderer (after the longer
# wait without a report), so that a software renderer's first frame with the scene is
# already a low-graphics one; in low graphics only this long after the report, so that
# the readouts are live before the browser stalls on compiling the scene's shaders (a
# second or more in software GL).
_SCENE_AFTER_REPORT_S = 1.0
_SCENE_WAIT_S = 3.0


def machine_x_range_m(system: SystemConfig) -> tuple[float, float]:
    """The x range the drawn machine takes, from its pressure scale to its wall (m)."""
    layout = CylinderLayout.from_system(system)
    return layout.left_cap_x_m - _SCALE_MARGIN_M, layout.wall_x_m + _WALL_MARGIN_M


@dataclass(frozen=True)
class SessionOptions:
    """How a session paces itself.

    Attributes
    ----------
    frame_rate_hz : float
        Updates sent per second (at most 30).
    plot_every : int
        Redraw the charts every this many frames.
    max_lag_s : float
        Wall time of simulation debt kept before the session declares itself behind.
    scene_every, low_scene_every : int
        Send the scene every this many frames, in full and in low-graphics mode.
    """

    frame_rate_hz: float = 30.0
    plot_every: int = 3
    max_lag_s: float = 0.25
    scene_every: int = 1
    low_scene_every: int = 30

    def __post_init__(self):
        if not 0 < self.frame_rate_hz <= 30:
            raise ValueError(f"frame_rate_hz: must be in (0, 30], got {self.frame_rate_hz}")
        for name in ("plot_every", "scene_every", "low_scene_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: must be >= 1, got {getattr(self, name)}")


class DashboardSession:
    """The live simulation of one client, drawn on its own scene and GUI.

    Parameters
    ----------
    client : viser.ClientHandle
        The browser tab.
    runs_client, runs_poller : RunsClient, RunsPoller or None
        The job API, or None when it is not connected.
    controller_factory : callable
        Builds controllers (``build_controller`` in the app).
    options : SessionOptions
        Pacing.
    clock : callable
        The clock of :attr:`last_input` (seconds; the dashboard's idle timeout reads it).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        runs_client: RunsClient | None,
        runs_poller: RunsPoller | None,
        controller_factory: ControllerFactory,
        options: SessionOptions = SessionOptions(),
        clock: Callable[[], float] = time.monotonic,
    ):
        self.client = client
        self.options = options
        self.clock = clock
        self.last_input = clock()
        base = SimulationConfig()
        self.simulation = LiveSimulation(
            config_from_controls(ControlValues(), base), controller_factory, window_s=KEPT_WINDOW_S
        )
        self.playing = True
        self.speed = 1.0
        self.low_graphics = False
        self.graphics_mode = "auto"
        self.renderer = ""
        self.exaggeration = 1.0
        self.scene: DdcScene | None = None  # built once the page says how it draws
        self._scene_due = time.monotonic() + _SCENE_WAIT_S
        self.achieved_speed = 0.0
        self.behind = False
        self.frames_sent = 0
        self.frame_times: deque[float] = deque(maxlen=600)
        self.latencies_s: deque[float] = deque(maxlen=200)
        self.trials = TrialTracker()
        self.saved = SavedTries(runs_client) if runs_client is not None else None
        self._values_of: dict[int, ControlValues] = {0: ControlValues()}
        self._step_pending = False
        self._requested_at: dict[int, float] = {}
        self._requests_lock = threading.Lock()
        self._recent: deque[tuple[float, float]] = deque(maxlen=int(options.frame_rate_hz) + 1)
        self._stop = threading.Event()
        gui = client.gui
        with client.atomic():
            self.live = LivePanel(gui)
            tabs = gui.add_tab_group()
            icons = dict(TAB_ICONS)
            tune, plots = (tabs.add_tab(name, icons[name]) for name in ("Tune", "Plots"))
            with tune:
                self.controls = ControlPanel(
                    gui, self._on_settings, self._on_transport, self._on_view, view_tab=plots
                )
            with plots:
                self.plots = PlotsPanel(gui, self.simulation.plant.n_chambers)
            with tabs.add_tab("Tries", icons["Tries"]):
                self.tries = TriesPanel(gui, self._apply_values, self._export_tries)
            with tabs.add_tab("Runs", icons["Runs"]):
                self.runs = RunsPanel(
                    gui,
                    runs_client,
                    runs_poller,
                    lambda: self.simulation.requested_config,
                    self.touch,
                )
            with tabs.add_tab("Lab", icons["Lab"]):
                self.lab = LabPanel(gui, self._apply_preset, self._export_window)
            with tabs.add_tab("Class", icons["Class"]):
                feed = ClassFeed(runs_client) if runs_client is not None else None
                self.class_panel = ClassPanel(gui, feed, self.touch, self._send_file)
            self.bridge = ClientBridge(
                gui,
                self._on_info,
                self._on_typed,
                typed_boxes=tuple(self.controls.weight_boxes),
                hidden_number_boxes=tuple(
                    element_uuid(slider) for slider, _ in self.controls.weight_controls.values()
                ),
                slider_units=self.controls.slider_units(),
            )
        client.camera.on_update(lambda _: self.touch())
        self._thread = threading.Thread(
            target=self._loop, daemon=True, name=f"ddc-session-{client.client_id}"
        )
        self._thread.start()

    # -- callbacks (viser's threads) -------------------------------------------------

    def touch(self) -> None:
        """Note user input now (the idle timeout counts from the last one)."""
        self.last_input = self.clock()

    def _on_settings(self, values: ControlValues) -> None:
        self.touch()
        try:
            config = config_from_controls(values, self.simulation.requested_config)
        except ValidationError as exc:
            self.controls.message.content = f"**not applied:** {format_validation_error(exc)}"
            return
        except ValueError as exc:
            self.controls.message.content = f"**not applied:** {exc}"
            return
        with self._requests_lock:
            version = self.simulation.request(config)
            self._values_of[version] = values
            self._requested_at[version] = time.perf_counter()

    def _values_of_version(self, version: int) -> ControlValues:
        """The controls behind settings ``version`` (in effect); older ones are dropped,
        so that the map holds only what is in effect or queued."""
        with self._requests_lock:
            for old in [v for v in self._values_of if v < version]:
                del self._values_of[old]
            return self._values_of.get(version, ControlValues())

    def _apply_values(self, values: ControlValues) -> None:
        """Presets, "Back to try", "Defaults" and URL parameters: all controls at once."""
        self.touch()
        self.controls.set_values(values)

    def _apply_preset(self, preset: LabPreset, whole: bool) -> None:
        """A Lab-tab preset: the controller and its tuning, or (whole) every setting."""
        self._apply_values(preset.applied_to(self.controls.values(), whole))
        kind = "Whole preset" if whole else "Preset"
        self.lab.notes.content = f"**{kind} applied:** {preset.summary(whole)}"

    def _on_typed(self, uuid: str, text: str) -> None:
        self.touch()
        self.controls.apply_typed(uuid, text)

    def _on_transport(self, action: str) -> None:
        self.touch()
        if action == "reset":
            self.simulation.request_reset()
        elif action == "defaults":
            self.controls.set_view(speed="1x")
            self._apply_values(ControlValues())
        elif action == "step":
            self.playing = False
            self._step_pending = True
        else:
            self.playing = action == "play"
        self.controls.show_playing(self.playing)

    def _on_view(self, speed: float, exaggeration: float, graphics: str) -> None:
        self.touch()
        self.speed = speed
        self.exaggeration = exaggeration
        self.graphics_mode = graphics
        self._choose_graphics()

    def _choose_graphics(self) -> None:
        software = any(
            s in self.renderer.lower() for s in ("swiftshader", "llvmpipe", "software", "none")
        )
        self.low_graphics = self.graphics_mode == "low" or (
            self.graphics_mode == "auto" and software
        )
        why = " (software WebGL)" if self.graphics_mode == "auto" and software else ""
        self.live.render_note = (
            "software WebGL: the 3D view is updated once a second" if software else ""
        )
        self.controls.graphics_note.content = (
            f"_low graphics{why}: the 3D view is updated once a second_"
            if self.low_graphics
            else "_full graphics_"
        )

    def _on_info(self, info: dict) -> None:
        """The page's address, size and renderer: URL settings, graphics, framing."""
        first = not self.renderer
        self.renderer = str(info.get("renderer", "")) or "unknown"
        self._choose_graphics()
        if first:
            delay = _SCENE_AFTER_REPORT_S if self.low_graphics else 0.0
            self._scene_due = min(self._scene_due, time.monotonic() + delay)
        position, look_at = framed_camera(
            CAMERA_LOOK_AT,
            CAMERA_POSITION - CAMERA_LOOK_AT,
            machine_x_range_m(self.simulation.config.system),
            float(info.get("width") or 1366),
            float(info.get("height") or 768),
            float(self.client.camera.fov),
            PANEL_WIDTH_PX,
        )
        # Position first: viser's position setter shifts look_at by the same offset.
        self.client.camera.position = tuple(position)
        self.client.camera.look_at = tuple(look_at)
        if not first:
            return
        if info.get("key") and self.runs.key is None:  # kept for this browser session
            self.runs.enter_key(str(info["key"]))
        asked = settings_from_url(str(info.get("href", "")))
        self.controls.set_view(asked.speed, asked.graphics)
        if asked.values is not None:
            self.trials.drop_before(self.simulation.settings_version + 1)
            self.controls.set_values(asked.values)
        if asked.notes:
            self.lab.notes.content = "**URL parameters:** " + "; ".join(asked.notes)

    def _export_window(self, what: str) -> None:
        """``csv``/``json``: the last 10 s; ``loop-csv``/``loop-json``: the last whole
        loop of the trajectory."""
        self.touch()
        sim = self.simulation
        history, config = sim.history(), sim.config
        trajectory = self._values_of_version(sim.applied_version).trajectory
        fmt = what.removeprefix("loop-")
        if what.startswith("loop-"):
            loop = last_loop(history, sim.reference.t0_s, sim.reference.period_s)
            if loop is None:
                self.lab.notes.content = (
                    "**Export last loop:** no whole loop of this trajectory yet since its "
                    "last change or reset"
                )
                return
            history, name = loop, "ddc-last-loop"
        else:
            history, name = recent(history, CHART_WINDOW_S), "ddc-live-window"
        export = window_csv if fmt == "csv" else window_json
        content = export(history, config, trajectory)
        self.client.send_file_download(f"{name}.{fmt}", content, save_immediately=True)

    def _export_tries(self, fmt: str) -> None:
        self.touch()
        trials = self.trials.trials
        content = trials_csv(trials) if fmt == "csv" else trials_json(trials)
        self.client.send_file_download(f"ddc-tries.{fmt}", content, save_immediately=True)

    # -- the session thread ----------------------------------------------------------

    def stop(self) -> None:
        """End the session thread (on disconnect)."""
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)
        self.runs.close()
        if self.saved is not None:
            self.saved.close()
        if self.class_panel.feed is not None:
            self.class_panel.feed.stop()

    def _send_file(self, name: str, content: bytes) -> None:
        self.client.send_file_download(name, content, save_immediately=True)

    def end_idle(self, idle_timeout_s: float) -> None:
        """End the session after ``idle_timeout_s`` without input; the tab says so."""
        self.stop()
        self.client.gui.reset()
        self.client.gui.add_markdown(
            f"### Session ended\nNo input for {idle_timeout_s / 60:g} min, so this tab's "
            "live session ended and its slot went to others. Reload the page to start "
            "a new one."
        )

    @property
    def alive(self) -> bool:
        """Whether the session thread still runs."""
        return self._thread.is_alive()

    def _step_s(self) -> float:
        """One controller sample: T_s for the MPC, the FSA period for PID+FSA."""
        c = self.simulation.config.controller
        return c.fsa_period_s if c.kind == "pid" else c.sample_time_s

    def _loop(self) -> None:
        period = 1.0 / self.options.frame_rate_hz
        sim = self.simulation
        target = sim.t_s
        next_tick = time.perf_counter()
        dropped_s = 0.0
        while not self._stop.is_set():
            if sim.reset_pending:
                sim.reset()
                target = sim.t_s
            t_before = sim.t_s
            if self.playing and sim.status == "running":
                target += (period + dropped_s) * self.speed  # one frame of wall time
                lag_cap = t_before + self.options.max_lag_s * self.speed
                capped = target > lag_cap
                target = min(target, lag_cap)
                self._advance(target, 0.5 * period)
                self._measure_speed(time.perf_counter(), sim.t_s)
                self.behind = capped or (
                    len(self._recent) > 10 and self.achieved_speed < 0.9 * self.speed
                )
            else:
                if self._step_pending and sim.status == "running":
                    self._step_pending = False
                    self._advance(sim.t_s + self._step_s(), None)
                target = sim.t_s
                self._recent.clear()
                self.achieved_speed = 0.0
                self.behind = False
            if self._stop.is_set():
                return
            try:
                self._send_frame()
            except Exception:  # keep the session alive; the next frame tries again
                log.exception("session %s: frame not sent", self.client.client_id)
            next_tick += period
            pause = next_tick - time.perf_counter()
            dropped_s = 0.0
            if pause < -_CATCH_UP_FRAMES * period:  # too far behind: drop those frames
                dropped_s = -pause
                next_tick = time.perf_counter()
            self._stop.wait(max(pause, 0.0))

    def _advance(self, target: float, budget_s: float | None) -> None:
        self.simulation.advance(target, wall_budget_s=budget_s)  # errors: status "error"

    def _measure_speed(self, wall_s: float, sim_s: float) -> None:
        """Simulated seconds per wall second over the last second of frames."""
        if self._recent and sim_s < self._recent[-1][1]:  # a reset restarted the clock
            self._recent.clear()
        self._recent.append((wall_s, sim_s))
        (w0, s0), (w1, s1) = self._recent[0], self._recent[-1]
        self.achieved_speed = (s1 - s0) / (w1 - w0) if w1 > w0 else self.speed

    def _send_frame(self) -> None:
        sim = self.simulation
        frame = sim.frame()
        o = self.options
        plot = self.frames_sent % o.plot_every == 0
        scene_every = o.low_scene_every if self.low_graphics else o.scene_every
        with self.client.atomic():
            new = self.scene is None and time.monotonic() >= self._scene_due
            if new:
                self.scene = DdcScene(self.client.scene, sim.config.system)
            if self.scene is not None:
                self.scene.set_exaggeration(self.exaggeration)
                self.scene.show_grid(not self.low_graphics)
                if new or self.frames_sent % scene_every == 0:
                    self.scene.update(frame)
            if plot:
                history = recent(sim.history(), CHART_WINDOW_S)
                values = self._values_of_version(frame.settings_version)
                n_trials = len(self.trials.trials)
                reference = sim.reference
                self.trials.observe(frame, history, values, (reference.t0_s, reference.period_s))
                self.live.update_error(frame, history, list(self.simulation.spans))
                self.plots.update(history)
                key = self.runs.key if self.runs.keys_required else None
                loaded = self.saved is not None and self.saved.sync(key, self.trials, n_trials)
                self.class_panel.refresh(key)
                if loaded or len(self.trials.trials) != n_trials:
                    self.tries.show(self.trials.trials)
            current = self.trials.current()
            since = f"since t = {self.trials.since_s:.1f} s ({self.trials.reason})"
            self.live.update_readouts(
                frame, current, since, self.achieved_speed, self.speed, self.behind, self.playing
            )
            self.runs.refresh()
        sent = time.perf_counter()
        self.frames_sent += 1
        self.frame_times.append(sent)
        with self._requests_lock:
            done = [v for v in self._requested_at if v <= frame.settings_version]
            for version in done:
                self.latencies_s.append(sent - self._requested_at.pop(version))
