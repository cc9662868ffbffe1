"""The dashboard server: a viser app with one live session per browser tab.

``start_dashboard(host, port, api_url)`` is what ``ddc serve`` and ``ddc dashboard``
call. It returns at once; the returned :class:`Dashboard` serves until ``stop()``.
"""

from __future__ import annotations

import threading

import viser

from ddc_core.config import Mpc1Config, Mpc2Config, PlantConfig, SimulationConfig
from ddc_core.simulation import build_controller

from .defaults import DEFAULT_MAX_SESSIONS
from .live import ControllerFactory, LiveSimulation
from .runs import RunsClient, RunsPoller
from .session import DashboardSession, SessionOptions

__all__ = ["Dashboard", "start_dashboard", "DEFAULT_MAX_SESSIONS", "warm_up"]

_DEFAULT_OPTIONS = SessionOptions()


def warm_up() -> None:
    """Load the numba kernels of both plants and of the MPC solver now, rather than in
    the first session that uses them."""
    for kind in ("ideal", "hydraulic"):
        LiveSimulation(SimulationConfig(plant=PlantConfig(kind=kind))).advance(0.06)
    for controller in (Mpc1Config(), Mpc2Config()):
        LiveSimulation(SimulationConfig(controller=controller)).advance(0.2)


class Dashboard:
    """A running dashboard: viser server, sessions and the runs poller.

    Parameters
    ----------
    host, port : str, int
        Where viser listens (port 0 picks a free one).
    api_url : str or None
        Base URL of the job API; None leaves the runs panel disconnected.
    max_sessions : int
        Live sessions at once; later tabs get a message instead.
    controller_factory : callable
        Builds a controller from a config (``build_controller``).
    options : SessionOptions
        Pacing of every session.
    runs_period_s : float
        How often the recent-runs list is fetched.
    api_key : str or None
        The key the runs panel submits and lists with, when the API has keys.
    """

    def __init__(self, host: str, port: int, api_url: str | None = None,
                 max_sessions: int = DEFAULT_MAX_SESSIONS,
                 controller_factory: ControllerFactory = build_controller,
                 options: SessionOptions = _DEFAULT_OPTIONS, runs_period_s: float = 3.0,
                 api_key: str | None = None):
        if not 1 <= max_sessions <= 1000:
            raise ValueError(f"max_sessions: must be 1..1000, got {max_sessions}")
        if not 0 <= port <= 65535:
            raise ValueError(f"port: must be 0..65535, got {port}")
        self.api_url = api_url
        self.max_sessions = max_sessions
        self.controller_factory = controller_factory
        self.options = options
        self.sessions: dict[int, DashboardSession] = {}
        self.rejected: set[int] = set()
        self._gone: set[int] = set()
        self._lock = threading.Lock()
        self.runs_client = RunsClient(api_url, api_key=api_key) if api_url else None
        self.runs_poller = (RunsPoller(self.runs_client, runs_period_s)
                            if self.runs_client else None)
        warm_up()
        self.server = viser.ViserServer(host=host, port=port, label="DDC live dashboard",
                                        verbose=False)
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        self.server.scene.add_grid("/grid", width=4.0, height=2.0, cell_size=0.1,
                                   position=(0.4, 0.0, -0.62))
        self.server.initial_camera.position = (0.72, -1.45, 0.5)
        self.server.initial_camera.look_at = (0.72, 0.0, -0.1)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        """The port viser listens on."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """The dashboard's address."""
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{self.port}"

    def _connect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            full = len(self.sessions) >= self.max_sessions
            if full:
                self.rejected.add(client.client_id)
        if full:
            client.gui.add_markdown(
                f"### Dashboard full\nAll {self.max_sessions} live sessions are in use. "
                "Close another tab, or reload this page in a while.")
            return
        session = DashboardSession(client, self.runs_client, self.runs_poller,
                                   self.controller_factory, self.options)
        with self._lock:
            gone = client.client_id in self._gone
            self._gone.discard(client.client_id)
            if not gone:
                self.sessions[client.client_id] = session
        if gone:
            session.stop()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
            if client.client_id in self.rejected:
                self.rejected.discard(client.client_id)
            elif session is None:  # left while its session was still being built
                self._gone.add(client.client_id)
        if session is not None:
            session.stop()

    def stop(self) -> None:
        """End every session, the poller and the viser server."""
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for session in sessions:
            session.stop()
        if self.runs_poller is not None:
            self.runs_poller.stop()
        self.server.stop()


def start_dashboard(host: str, port: int, api_url: str | None = None,
                    max_sessions: int = DEFAULT_MAX_SESSIONS,
                    api_key: str | None = None) -> Dashboard:
    """Start the dashboard in the background and return its handle (``.stop()``).

    Parameters
    ----------
    host, port : str, int
        Where to listen.
    api_url : str or None
        The job API's base URL (``http://127.0.0.1:8000``), or None.
    max_sessions : int
        Cap on live sessions.
    api_key : str or None
        The job API key the runs panel uses (``ddc serve`` passes the first of
        ``DDC_API_KEYS``).
    """
    return Dashboard(host, port, api_url, max_sessions=max_sessions, api_key=api_key)
