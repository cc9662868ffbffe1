"""One browser tab's dashboard: its own simulation, scene and GUI, and the thread that
paces them.

The thread runs at ``frame_rate_hz`` (30 by default): each tick it advances the
simulation by one frame of wall time x speed (spending at most half a frame on it),
then sends one batched update (``client.atomic()``) of the scene and readouts; the
charts are redrawn every ``plot_every`` ticks. A tick that comes late is made up for
(up to three frames), so that the rate holds at 30/s on a loaded machine. When the
simulation cannot keep up, the debt is capped at ``max_lag_s`` of wall time (so it
never runs away) and the panel says it is behind.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass

import viser
from pydantic import ValidationError

from ddc_core.config import SimulationConfig
from ddc_core.errors import format_validation_error

from .controls import CONTROLLER_LABELS, ControlValues, config_from_controls
from .live import ControllerFactory, LiveSimulation
from .panels import ControlPanel, LivePanel
from .runs import RunsClient, RunsPoller
from .runs_panel import RunsPanel
from .scene import DdcScene

__all__ = ["DashboardSession", "SessionOptions"]

log = logging.getLogger(__name__)
_LABELS = {kind: label for label, kind in CONTROLLER_LABELS.items()}
# A late frame is made up for by sending the next ones at once, up to this many.
_CATCH_UP_FRAMES = 3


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
    """

    frame_rate_hz: float = 30.0
    plot_every: int = 3
    max_lag_s: float = 0.25

    def __post_init__(self):
        if not 0 < self.frame_rate_hz <= 30:
            raise ValueError(f"frame_rate_hz: must be in (0, 30], got {self.frame_rate_hz}")
        if self.plot_every < 1:
            raise ValueError(f"plot_every: must be >= 1, got {self.plot_every}")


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
    """

    def __init__(self, client: viser.ClientHandle, runs_client: RunsClient | None,
                 runs_poller: RunsPoller | None, controller_factory: ControllerFactory,
                 options: SessionOptions = SessionOptions()):
        self.client = client
        self.options = options
        self.last_input = time.monotonic()
        base = SimulationConfig()
        self.simulation = LiveSimulation(config_from_controls(ControlValues(), base),
                                         controller_factory)
        self.playing = True
        self.speed = 1.0
        self.achieved_speed = 0.0
        self.behind = False
        self.frames_sent = 0
        self.frame_times = deque(maxlen=600)
        self.latencies_s: deque[float] = deque(maxlen=200)
        self._requested_at: dict[int, float] = {}
        self._requests_lock = threading.Lock()
        self._recent: deque[tuple[float, float]] = deque(maxlen=int(options.frame_rate_hz) + 1)
        self._stop = threading.Event()
        gui = client.gui
        with client.atomic():
            self.scene = DdcScene(client.scene, self.simulation.config.system)
            gui.add_markdown("### DDC live dashboard")
            self.live = LivePanel(gui, self.simulation.plant.n_chambers)
            self.controls = ControlPanel(gui, self._on_settings, self._on_transport,
                                         self._on_view)
            self.runs = RunsPanel(gui, runs_client, runs_poller,
                                  lambda: self.simulation.requested_config, self.touch)
        client.camera.on_update(lambda _: self.touch())
        self._thread = threading.Thread(target=self._loop, daemon=True,
                                        name=f"ddc-session-{client.client_id}")
        self._thread.start()

    # -- callbacks (viser's threads) -------------------------------------------------

    def touch(self) -> None:
        """Note user input now (the idle timeout counts from the last one)."""
        self.last_input = time.monotonic()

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
        self.controls.message.content = ""
        with self._requests_lock:
            version = self.simulation.request(config)
            self._requested_at[version] = time.perf_counter()

    def _on_transport(self, action: str) -> None:
        self.touch()
        if action == "reset":
            self.simulation.request_reset()
        else:
            self.playing = action == "play"
            self.controls.show_playing(self.playing)

    def _on_view(self, speed: float, exaggeration: float) -> None:
        self.touch()
        self.speed = speed
        self.scene.set_exaggeration(exaggeration)

    # -- the session thread ----------------------------------------------------------

    def stop(self) -> None:
        """End the session thread (on disconnect)."""
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)
        self.runs.close()

    def end_idle(self, idle_timeout_s: float) -> None:
        """End the session after ``idle_timeout_s`` without input; the tab says so."""
        self.stop()
        self.client.gui.reset()
        self.client.gui.add_markdown(
            f"### Session ended\nNo input for {idle_timeout_s / 60:g} min, so this tab's "
            "live session ended and its slot went to others. Reload the page to start "
            "a new one.")

    @property
    def alive(self) -> bool:
        """Whether the session thread still runs."""
        return self._thread.is_alive()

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
                target += (period + dropped_s) * self.speed    # one frame of wall time
                lag_cap = t_before + self.options.max_lag_s * self.speed
                capped = target > lag_cap
                target = min(target, lag_cap)
                try:
                    sim.advance(target, wall_budget_s=0.5 * period)
                except Exception as exc:  # a controller error pauses, shown in the panel
                    sim.status, sim.message = "error", f"controller error: {exc!r}"
                self._measure_speed(time.perf_counter(), sim.t_s)
                self.behind = capped or (len(self._recent) > 10
                                         and self.achieved_speed < 0.9 * self.speed)
            else:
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
            if pause < -_CATCH_UP_FRAMES * period:   # too far behind: drop those frames
                dropped_s = -pause
                next_tick = time.perf_counter()
            self._stop.wait(max(pause, 0.0))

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
        with self.client.atomic():
            self.scene.update(frame)
            self.live.update_readouts(frame, self.achieved_speed, self.speed, self.behind,
                                      self.playing)
            if self.frames_sent % self.options.plot_every == 0:
                self.live.update_plots(sim.history())
            self.runs.refresh()
            if sim.controller_message and frame.settings_version == sim.settings_version:
                self.controls.show_controller(_LABELS[frame.config.controller.kind])
                self.controls.message.content = f"**{sim.controller_message}**"
        sent = time.perf_counter()
        self.frames_sent += 1
        self.frame_times.append(sent)
        with self._requests_lock:
            done = [v for v in self._requested_at if v <= frame.settings_version]
            for version in done:
                self.latencies_s.append(sent - self._requested_at.pop(version))
