"""A live closed-loop simulation that a dashboard session steps in real time.

The closed loop is :class:`~ddc_core.engine.ClosedLoop`, the engine of batch runs:
same plant, controllers, kernels and metric code, so a live run gives the very samples
of a batch run of the same config. What live use adds is here: settings requested
from another thread (applied at the start of the next :meth:`LiveSimulation.advance`),
a reference that loops, a sliding window of samples for the plots and what the
dashboard reads (:meth:`~LiveSimulation.frame`, :meth:`~LiveSimulation.history`,
:meth:`~LiveSimulation.metrics`).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ddc_core.config import SimulationConfig
from ddc_core.controllers.base import Controller
from ddc_core.engine import ClosedLoop, ControllerFactory, build_controller
from ddc_core.engine_record import WindowRecorder
from ddc_core.plants import Plant
from ddc_core.status import RunStatus
from ddc_core.trajectory import Trajectory

__all__ = [
    "LiveSimulation",
    "LiveFrame",
    "LiveMetrics",
    "LoopingReference",
    "ControllerFactory",
    "SettingsSpan",
]

# Settings changes remembered (for the e(t) chart's window): bounded, so a long session
# holds no more.
MAX_SPANS = 64


class LoopingReference:
    """A :class:`Trajectory` that starts at ``t0_s`` and repeats after its end.

    Parameters
    ----------
    trajectory : Trajectory
        The reference to loop.
    t0_s : float
        Simulation time at which its first period starts.
    """

    def __init__(self, trajectory: Trajectory, t0_s: float = 0.0):
        self.trajectory = trajectory
        self.config = trajectory.config
        self.t0_s = t0_s
        self.period_s = trajectory.duration_s
        self.duration_s = math.inf

    def sample(self, t_s: Any) -> tuple[np.ndarray, np.ndarray]:
        """Reference position (m) and velocity (m/s) at simulation times ``t_s``."""
        local = np.maximum(np.asarray(t_s, dtype=float) - self.t0_s, 0.0)
        return self.trajectory.sample(np.mod(local, self.period_s))


@dataclass(frozen=True)
class SettingsSpan:
    """Settings in effect from ``start_s`` on; the controller in effect samples at
    ``controller_t0_s + k * T_s``."""

    start_s: float
    config: SimulationConfig
    controller_t0_s: float


@dataclass(frozen=True)
class LiveMetrics:
    """Running figures since the last reset (error in mm, power in kW, time in s).

    The first five are the batch run's :class:`~ddc_core.metrics.Metrics` of the same
    name, from the same code; the solve times are per controller decision.
    """

    e_rms_mm: float
    e_max_mm: float
    p_used_kw: float
    e_used_kj: float
    n_shift: int
    solve_time_last_s: float
    solve_time_mean_s: float
    solve_time_max_s: float


@dataclass(frozen=True)
class LiveFrame:
    """What one dashboard frame shows: the state, reference, valves and metrics."""

    t_s: float
    x_m: float
    x_ref_m: float
    v_m_s: float
    level: int
    force_n: float
    pressures_pa: np.ndarray
    valve_openings: np.ndarray
    metrics: LiveMetrics
    config: SimulationConfig
    status: RunStatus
    message: str
    settings_version: int


class LiveSimulation:
    """One session's closed loop, advanced on demand and retuned while it runs.

    Parameters
    ----------
    config : SimulationConfig
        The initial settings (system, plant, controller, trajectory).
    controller_factory : callable
        Builds a controller from a config; :func:`build_controller` by default.
    sample_period_s : float
        Period of the plot samples. The metrics take every 1 ms sample, as a batch
        run's do.
    window_s : float
        Length of the sliding window kept for the plots.
    fused : bool
        Let the built-in PID+FSA run its samples in one numba call, as ``simulate``
        does (same numbers); every other controller is always called through ``step``.
    """

    def __init__(
        self,
        config: SimulationConfig,
        controller_factory: ControllerFactory = build_controller,
        sample_period_s: float = 0.02,
        window_s: float = 10.0,
        fused: bool = True,
    ):
        self.factory = controller_factory
        self.fused = fused
        self.sample_period_s = sample_period_s
        self.window_s = window_s
        self._lock = threading.Lock()
        self._pending: SimulationConfig | None = None
        self._pending_reset = False
        self.settings_version = 0
        self.applied_version = 0
        self.spans: deque[SettingsSpan] = deque(maxlen=MAX_SPANS)
        self.engine: ClosedLoop = self._new_engine(config)

    # -- settings -------------------------------------------------------------------

    def request(self, config: SimulationConfig) -> int:
        """Queue new settings; they apply at the start of the next :meth:`advance`.

        Returns
        -------
        int
            The settings version; :attr:`LiveFrame.settings_version` reaches it once
            the settings are in effect.
        """
        with self._lock:
            self._pending = config
            self.settings_version += 1
            return self.settings_version

    @property
    def requested_config(self) -> SimulationConfig:
        """The newest settings, applied or still queued."""
        with self._lock:
            return self._pending if self._pending is not None else self.config

    @property
    def reset_pending(self) -> bool:
        """Whether :meth:`request_reset` was called and the reset is still to come."""
        with self._lock:
            return self._pending_reset

    def request_reset(self) -> None:
        """Restart from t = 0 at the start of the next :meth:`advance`."""
        with self._lock:
            self._pending_reset = True

    def reset(self) -> None:
        """Restart at t = 0 with the newest settings: load at rest at the reference
        start, controller rebuilt, metrics and plots cleared."""
        with self._lock:
            self._pending_reset = False
            new, self._pending = self._pending, None
            version = self.settings_version
        self.engine = self._new_engine(new if new is not None else self.engine.config)
        self.applied_version = version

    def _new_engine(self, config: SimulationConfig) -> ClosedLoop:
        window = max(1, int(round(self.window_s / self.sample_period_s)))
        n_chambers = len(config.system.chamber_areas_m2)
        self.spans.clear()
        self.spans.append(SettingsSpan(0.0, config, 0.0))
        return ClosedLoop(
            config,
            reference=LoopingReference(Trajectory(config.trajectory), 0.0),
            recorder_factory=lambda c: WindowRecorder(
                window, n_chambers, period_s=self.sample_period_s
            ),
            controller_factory=self.factory,
            fused=self.fused,
            endless=True,
        )

    def _apply_pending(self) -> None:
        with self._lock:
            new, self._pending = self._pending, None
            version = self.settings_version
        if new is not None:
            if new.system != self.config.system:
                self.request(new)
                self.reset()
                return
            reference = None
            if new.trajectory != self.config.trajectory:
                reference = LoopingReference(Trajectory(new.trajectory), self.t_s)
            controller = self.engine.controller
            self.engine.apply(new, reference)
            rebuilt = self.engine.controller is not controller  # it samples from now on
            t0 = self.t_s if rebuilt else self.spans[-1].controller_t0_s
            self.spans.append(SettingsSpan(self.t_s, self.config, t0))
        self.applied_version = version

    # -- stepping -------------------------------------------------------------------

    def advance(self, until_t_s: float, wall_budget_s: float | None = None) -> float:
        """Apply queued settings, then step until simulation time ``until_t_s`` (or
        until the wall budget is spent). A controller error stops the run with status
        ``error`` and the error in :attr:`message`.

        Returns
        -------
        float
            The simulation time reached (``until_t_s`` rounded up to a whole plant
            step, or a whole PID sample for the fused PID+FSA).
        """
        if self.reset_pending:
            self.reset()
        if self.status is not RunStatus.RUNNING:
            return self.t_s
        try:
            self._apply_pending()
            self.engine.advance(until_t_s, wall_budget_s=wall_budget_s)
        except Exception:
            if self.engine.status is not RunStatus.ERROR:
                raise  # not the controller's: a fault of the loop itself
        return self.t_s

    # -- reading --------------------------------------------------------------------

    @property
    def config(self) -> SimulationConfig:
        """The settings in effect."""
        return self.engine.config

    @property
    def plant(self) -> Plant:
        """The plant now run."""
        return self.engine.plant

    @property
    def controller(self) -> Controller:
        """The controller now run."""
        return self.engine.controller

    @property
    def reference(self) -> Any:
        """The (looping) reference now tracked."""
        return self.engine.reference

    @property
    def t_s(self) -> float:
        """Simulation time."""
        return self.engine.t_s

    @property
    def status(self) -> RunStatus:
        """``running``, or why the run stopped (``stroke_exceeded``, ``error``)."""
        return self.engine.status

    @property
    def message(self) -> str:
        """Why the run stopped, with what to do; empty while it runs."""
        status = self.engine.status
        if status is RunStatus.RUNNING:
            return ""
        return f"{self.engine.message}; press reset"

    @property
    def window(self) -> WindowRecorder:
        """The sliding window of samples."""
        recorder = self.engine.recorder
        assert isinstance(recorder, WindowRecorder)
        return recorder

    def metrics(self) -> LiveMetrics:
        """The running metrics since the last reset (the batch metric code)."""
        m = self.engine.metrics()
        window = self.window
        times = window.step_times()
        return LiveMetrics(
            e_rms_mm=m.e_rms_mm,
            e_max_mm=m.e_max_mm,
            p_used_kw=m.p_used_kw,
            e_used_kj=m.e_used_kj,
            n_shift=m.n_shift,
            solve_time_last_s=window.last_step_time_s,
            solve_time_mean_s=float(times.mean()) if times.size else 0.0,
            solve_time_max_s=window.max_step_time_s,
        )

    def frame(self) -> LiveFrame:
        """A snapshot of the present state for the scene and panels."""
        plant = self.plant
        s = plant.state
        return LiveFrame(
            t_s=self.t_s,
            x_m=s.x_m,
            x_ref_m=float(self.reference.sample(self.t_s)[0][0]),
            v_m_s=s.v_m_s,
            level=s.level,
            force_n=float(np.dot(plant.dirs * plant.areas, s.pressures_pa)),
            pressures_pa=s.pressures_pa,
            valve_openings=plant.u.copy(),
            metrics=self.metrics(),
            config=self.config,
            status=self.status,
            message=self.message,
            settings_version=self.applied_version,
        )

    def history(self) -> dict[str, np.ndarray]:
        """The sliding window: ``t_s``, ``x_m``, ``x_ref_m``, ``level``, ``power_w``,
        ``energy_j`` and ``p{i}_pa`` per chamber, oldest first."""
        return self.window.history()
