"""The dashboard server: a viser app with one live session per browser tab.

``start_dashboard(host, port, api_url, ...)`` is what ``ddc serve`` and ``ddc dashboard``
call. It returns at once; the returned :class:`Dashboard` serves until ``stop()``.

Tabs beyond ``max_sessions`` wait on a "Dashboard full" page and join, oldest first,
as soon as a slot frees; a session without user input (controls or camera) for
``idle_timeout_s`` ends and frees its slot. Websockets from foreign web pages are
refused (:mod:`web.origins`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable

import viser

from ddc_core.config import Mpc1Config, Mpc2Config, PlantConfig, SimulationConfig
from ddc_core.simulation import build_controller

from .defaults import DEFAULT_IDLE_TIMEOUT_S, DEFAULT_MAX_SESSIONS
from .handshake import install_connect_at_handshake
from .live import ControllerFactory, LiveSimulation
from .origins import OriginPolicy, install_origin_check
from .runs import RunsClient, RunsPoller
from .scene import configure_lighting
from .session import (
    CAMERA_LOOK_AT,
    CAMERA_POSITION,
    TAB_ICONS,
    DashboardSession,
    SessionOptions,
)
from .viser_private import icon_svg

__all__ = ["Dashboard", "start_dashboard", "DEFAULT_MAX_SESSIONS", "warm_up"]

_DEFAULT_OPTIONS = SessionOptions()


def warm_up() -> None:
    """Load the numba kernels of both plants and of the MPC solver, and the panel's tab
    icons (0.3 s), now rather than in the first sessions that use them."""
    for _, icon in TAB_ICONS:
        icon_svg(icon)
    for kind in ("ideal", "hydraulic"):
        LiveSimulation(SimulationConfig(plant=PlantConfig(kind=kind))).advance(0.06)
    for controller in (Mpc1Config(), Mpc2Config()):
        LiveSimulation(SimulationConfig(controller=controller)).advance(0.2)


class Dashboard:
    """A running dashboard: viser server, sessions, the waiting tabs and the runs poller.

    Parameters
    ----------
    host, port : str, int
        Where viser listens (port 0 picks a free one).
    api_url : str or None
        Base URL of the job API; None leaves the runs panel disconnected.
    max_sessions : int
        Live sessions at once; later tabs wait on a "full" page.
    controller_factory : callable
        Builds a controller from a config (``build_controller``).
    options : SessionOptions
        Pacing of every session.
    runs_period_s : float
        How often the recent-runs lists are fetched (once per key in use).
    allow_origins : iterable of str
        Origins besides the dashboard's own whose pages may open its websocket.
    idle_timeout_s : float
        A session without user input this long ends and frees its slot.
    clock : callable
        The clock the idle timeout is measured on (seconds; tests pass their own).

    Attributes
    ----------
    idle_checks : int
        How many times the idle sessions have been looked for (about once a second).
    """

    def __init__(
        self,
        host: str,
        port: int,
        api_url: str | None = None,
        max_sessions: int = DEFAULT_MAX_SESSIONS,
        controller_factory: ControllerFactory = build_controller,
        options: SessionOptions = _DEFAULT_OPTIONS,
        runs_period_s: float = 3.0,
        allow_origins: Iterable[str] = (),
        idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not 1 <= max_sessions <= 1000:
            raise ValueError(f"max_sessions: must be 1..1000, got {max_sessions}")
        if not 0 <= port <= 65535:
            raise ValueError(f"port: must be 0..65535, got {port}")
        if not 1.0 <= idle_timeout_s <= 86400.0:
            raise ValueError(f"idle_timeout_s: must be 1..86400 s, got {idle_timeout_s:g}")
        self.api_url = api_url
        self.max_sessions = max_sessions
        self.controller_factory = controller_factory
        self.options = options
        self.idle_timeout_s = idle_timeout_s
        self.clock = clock
        self.idle_checks = 0
        self.origin_policy = OriginPolicy(allow_origins)
        self.sessions: dict[int, DashboardSession] = {}
        self.waiting: dict[int, tuple[viser.ClientHandle, viser.GuiMarkdownHandle]] = {}
        self.idle: set[int] = set()
        self.refused: set[int] = set()
        self._gone: set[int] = set()
        self._lock = threading.Lock()
        self.runs_client = RunsClient(api_url) if api_url else None
        self.runs_poller = RunsPoller(self.runs_client, runs_period_s) if self.runs_client else None
        warm_up()
        self.server = viser.ViserServer(
            host=host, port=port, label="DDC live dashboard", verbose=False
        )
        self.origin_policy.serve(host, self.server.get_port())
        install_origin_check(self.server, self.origin_policy, self.refused)
        install_connect_at_handshake(self.server, self.refused)
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        configure_lighting(self.server.scene)
        self.server.initial_camera.position = tuple(CAMERA_POSITION)
        self.server.initial_camera.look_at = tuple(CAMERA_LOOK_AT)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._stop = threading.Event()
        self._reaper = threading.Thread(target=self._reap_idle, name="ddc-idle-reaper", daemon=True)
        self._reaper.start()

    @property
    def port(self) -> int:
        """The port viser listens on."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """The dashboard's address."""
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{self.port}"

    @property
    def rejected(self) -> set[int]:
        """Ids of the tabs waiting for a slot."""
        return set(self.waiting)

    def _connect(self, client: viser.ClientHandle) -> None:
        if client.client_id in self.refused:
            return
        with self._lock:
            full = len(self.sessions) >= self.max_sessions or bool(self.waiting)
            if full:
                note = client.gui.add_markdown(self._full_text(len(self.waiting) + 1))
                self.waiting[client.client_id] = (client, note)
        if full:
            self._show_positions()
        else:
            self._start_session(client)

    def _full_text(self, position: int) -> str:
        return (
            f"### Dashboard full\nAll {self.max_sessions} live sessions are in use. "
            f"This page joins by itself as soon as one frees: number {position} in line "
            f"({len(self.waiting)} waiting). Sessions without input end after "
            f"{self.idle_timeout_s / 60:g} min."
        )

    def _show_positions(self) -> None:
        """Tell every waiting tab its present place in line."""
        with self._lock:
            notes = [note for _, note in self.waiting.values()]
            texts = [self._full_text(k) for k in range(1, len(notes) + 1)]
        for note, text in zip(notes, texts, strict=True):
            if note.content != text:
                note.content = text

    def _start_session(self, client: viser.ClientHandle) -> None:
        session = DashboardSession(
            client,
            self.runs_client,
            self.runs_poller,
            self.controller_factory,
            self.options,
            self.clock,
        )
        with self._lock:
            gone = client.client_id in self._gone
            self._gone.discard(client.client_id)
            if not gone:
                self.sessions[client.client_id] = session
        if gone:
            session.stop()

    def _admit_waiting(self) -> None:
        """Give free slots to the tabs that wait, oldest first."""
        while True:
            with self._lock:
                if not self.waiting or len(self.sessions) >= self.max_sessions:
                    return
                client_id = next(iter(self.waiting))
                client, note = self.waiting.pop(client_id)
            note.remove()
            self._start_session(client)
            self._show_positions()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
            known = (
                self.waiting.pop(client.client_id, None) is not None
                or client.client_id in self.idle
                or client.client_id in self.refused
            )
            self.idle.discard(client.client_id)
            self.refused.discard(client.client_id)
            if session is None and not known:  # left while its session was being built
                self._gone.add(client.client_id)
        if session is not None:
            session.stop()
        self._admit_waiting()
        self._show_positions()

    def _reap_idle(self) -> None:
        """End the sessions without user input for ``idle_timeout_s``."""
        while not self._stop.wait(min(1.0, self.idle_timeout_s / 4)):
            now = self.clock()
            with self._lock:
                idle = [
                    (cid, s)
                    for cid, s in self.sessions.items()
                    if now - s.last_input > self.idle_timeout_s
                ]
                for cid, _ in idle:
                    del self.sessions[cid]
                    self.idle.add(cid)
            for _, session in idle:
                session.end_idle(self.idle_timeout_s)
            if idle:
                self._admit_waiting()
            self.idle_checks += 1

    def stop(self) -> None:
        """End every session, the poller and the viser server."""
        self._stop.set()
        self._reaper.join(timeout=5)
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for session in sessions:
            session.stop()
        if self.runs_poller is not None:
            self.runs_poller.stop()
        if self.runs_client is not None:
            self.runs_client.close()
        self.server.stop()


def start_dashboard(
    host: str,
    port: int,
    api_url: str | None = None,
    max_sessions: int = DEFAULT_MAX_SESSIONS,
    allow_origins: Iterable[str] = (),
    idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
) -> Dashboard:
    """Start the dashboard in the background and return its handle (``.stop()``).

    Parameters
    ----------
    host, port : str, int
        Where to listen.
    api_url : str or None
        The job API's base URL (``http://127.0.0.1:8000``), or None. With API keys,
        each session uses the key its user enters; the dashboard holds none.
    max_sessions : int
        Cap on live sessions.
    allow_origins : iterable of str
        Embedding pages' origins allowed besides the dashboard's own.
    idle_timeout_s : float
        Idle time after which a session ends.
    """
    return Dashboard(
        host,
        port,
        api_url,
        max_sessions=max_sessions,
        allow_origins=allow_origins,
        idle_timeout_s=idle_timeout_s,
    )
