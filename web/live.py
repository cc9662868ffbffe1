"""A live closed-loop simulation that a dashboard session steps in real time.

It drives ``ddc_core`` as batch runs do: a :class:`~ddc_core.plants.Plant` advanced by
its numba kernels and any controller from
:func:`~ddc_core.simulation.build_controller` called through ``step`` once every
sample time. What the batch loop does not need is added here: settings that change
while it runs (applied at the next controller step), a trajectory that loops, running
metrics, and a sliding window of samples for the plots.

Live metrics are sampled every ``sample_period_s`` (20 ms by default), not every
1 ms as in a batch run: they show the trend while tuning; a full run through the job
API gives the exact figures.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ddc_core.config import SimulationConfig
from ddc_core.controllers.base import Controller
from ddc_core.controllers.pid import PidFsa
from ddc_core.plants import LEDGER_LINES, Plant
from ddc_core.simulation import build_controller, run_pid_block
from ddc_core.trajectory import Trajectory

__all__ = ["LiveSimulation", "LiveFrame", "LiveMetrics", "LoopingReference",
           "TUNABLE_FIELDS"]

# Controller fields that ``update()`` changes live; any other change builds a new one.
TUNABLE_FIELDS = {"pid": {"w4"}, "mpc1": {"w1", "w2"}, "mpc2": {"delta_m"}}
ControllerFactory = Callable[[SimulationConfig], Controller]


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

    def sample(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Reference position (m) and velocity (m/s) at simulation times ``t_s``."""
        local = np.maximum(np.asarray(t_s, dtype=float) - self.t0_s, 0.0)
        return self.trajectory.sample(np.mod(local, self.period_s))


@dataclass(frozen=True)
class LiveMetrics:
    """Running figures since the last reset (error in mm, power in kW, time in s)."""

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
    status: str
    message: str
    settings_version: int


@dataclass
class _Window:
    """A ring buffer of samples: time, x, x_ref, level, pressures, power, energy."""

    rows: int
    n_chambers: int
    data: np.ndarray = field(init=False)
    count: int = 0

    def __post_init__(self):
        self.data = np.zeros((self.rows, 6 + self.n_chambers))

    def push(self, row: np.ndarray) -> None:
        self.data[self.count % self.rows] = row
        self.count += 1

    def ordered(self) -> np.ndarray:
        if self.count <= self.rows:
            return self.data[:self.count]
        start = self.count % self.rows
        return np.concatenate([self.data[start:], self.data[:start]])


class LiveSimulation:
    """One session's closed loop, advanced on demand and retuned while it runs.

    Parameters
    ----------
    config : SimulationConfig
        The initial settings (system, plant, controller, trajectory).
    controller_factory : callable
        Builds a controller from a config; :func:`build_controller` by default.
    sample_period_s : float
        Period of the plot and metric samples.
    window_s : float
        Length of the sliding window kept for the plots.
    fused : bool
        Let the built-in PID+FSA run whole sample periods in one numba call, as
        ``simulate`` does (same numbers, about fifty times less Python per second);
        every other controller is always called through ``step``.
    """

    def __init__(self, config: SimulationConfig,
                 controller_factory: ControllerFactory = build_controller,
                 sample_period_s: float = 0.02, window_s: float = 10.0, fused: bool = True):
        self.factory = controller_factory
        self.fused = fused
        self.sample_period_s = sample_period_s
        self.window_s = window_s
        self._lock = threading.Lock()
        self._pending: SimulationConfig | None = None
        self._pending_reset = False
        self.settings_version = 0
        self.applied_version = 0
        self.config = config
        self.controller: Controller | None = None
        self.controller_kind: str | None = None
        self.controller_message = ""
        self.message = ""
        self.reset()

    # -- settings -------------------------------------------------------------------

    def request(self, config: SimulationConfig) -> int:
        """Queue new settings; they apply at the next controller step.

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
        old = self.config
        self.config = new if new is not None else old
        self.t_base_s = 0.0
        self.reference = LoopingReference(Trajectory(self.config.trajectory), 0.0)
        self.plant = self._new_plant(self.config, None)
        self.message = ""
        if not self._rebuild_controller(self.config):
            if self.controller is None:
                raise ImportError(self.controller_message)
            self.config = self.config.model_copy(update={"controller": old.controller})
            self.controller.reset(self.plant)
            self._controller_t0_s = self.t_s
        self.applied_version = version
        self.status = "running"
        self._energy_offset_j = 0.0
        self._shift_offset = 0
        self._sum_e2 = 0.0
        self._n_e = 0
        self._e_max = 0.0
        self._last_energy_j = 0.0
        self._solve_times = np.zeros(64)
        self._n_solve = 0
        self._solve_max = 0.0
        self._steps_to_control = 0
        self._level = self.plant.state.level
        self._per_sample = self._steps_per(self.sample_period_s)
        self._steps_to_sample = self._per_sample
        rows = int(round(self.window_s / self.sample_period_s))
        self.window = _Window(rows, self.plant.n_chambers)
        self._record_sample()

    def _new_plant(self, config: SimulationConfig, old: Plant | None) -> Plant:
        plant = Plant(config.system, config.plant.kind, config.plant.resolved_step_s)
        if old is None:
            x0 = float(self.reference.sample(0.0)[0][0])
            level = config.initial_level or plant.levels.nearest_zero_level()
            plant.reset(level, x0)
        else:
            s = old.state
            plant.reset(s.level, s.x_m, s.v_m_s)
        return plant

    def _rebuild_controller(self, config: SimulationConfig) -> bool:
        """Build the controller of ``config``; keep the old one if that fails."""
        try:
            controller = self.factory(config)
        except ImportError as exc:
            running = self.controller_kind
            still = f"; still running {running.upper()}" if running else ""
            self.controller_message = (f"controller {config.controller.kind.upper()} is not "
                                       f"available in this build ({exc}){still}")
            return False
        controller.reset(self.plant)
        self.controller = controller
        self._controller_t0_s = self.t_s
        self.controller_kind = config.controller.kind
        self.controller_message = ""
        return True

    def _apply_pending(self) -> None:
        with self._lock:
            new, self._pending = self._pending, None
            version = self.settings_version
        if new is None:
            self.applied_version = version
            return
        old = self.config
        if new.system != old.system:
            self.request(new)
            self.reset()
            return
        plant_changed = new.plant != old.plant
        if plant_changed:
            self._bank_plant_counters()
            self.plant = self._new_plant(new, self.plant)
            self._per_sample = self._steps_per(self.sample_period_s)
            self._steps_to_sample = self._per_sample
        if new.trajectory != old.trajectory:
            self.reference = LoopingReference(Trajectory(new.trajectory), self.t_s)
        if plant_changed or new.controller != old.controller:
            changed = _changed_fields(old.controller, new.controller)
            tunable = TUNABLE_FIELDS.get(new.controller.kind, set())
            if (not plant_changed and old.controller.kind == new.controller.kind
                    and changed <= tunable and hasattr(self.controller, "update")):
                self.controller.update(**{f: getattr(new.controller, f) for f in changed})
            elif not self._rebuild_controller(new):
                new = new.model_copy(update={"controller": old.controller})
        self.config = new
        self.applied_version = version

    # -- stepping -------------------------------------------------------------------

    @property
    def t_s(self) -> float:
        """Simulation time."""
        return self.t_base_s + int(self.plant.current[2]) * self.plant.step_s

    def _steps_per(self, period_s: float) -> int:
        return max(1, int(round(period_s / self.plant.step_s)))

    def _bank_plant_counters(self) -> None:
        """Carry energy, shifts and time over to the next plant object."""
        self._energy_offset_j = self._net_energy_j()
        self._shift_offset += int(self.plant.current[1])
        self.t_base_s = self.t_s

    def _net_energy_j(self) -> float:
        m = self.plant.n_lines
        led = self.plant.ledger
        return self._energy_offset_j + float(
            led[LEDGER_LINES:LEDGER_LINES + m].sum()
            - led[LEDGER_LINES + m:LEDGER_LINES + 2 * m].sum())

    def advance(self, until_t_s: float, wall_budget_s: float | None = None) -> float:
        """Step until simulation time ``until_t_s`` (or the wall budget is spent).

        Returns
        -------
        float
            The simulation time reached (``until_t_s`` rounded up to a whole plant
            step, or a whole PID sample for the fused PID+FSA).
        """
        with self._lock:
            do_reset = self._pending_reset
        if do_reset:
            self.reset()
        if self.status != "running":
            return self.t_s
        wall_end = None if wall_budget_s is None else time.perf_counter() + wall_budget_s
        while self.t_s < until_t_s - 1e-12:
            steps_left = max(1, math.ceil((until_t_s - self.t_s) / self.plant.step_s - 1e-9))
            if self._steps_to_control == 0:
                if wall_end is not None and time.perf_counter() > wall_end:
                    break
                self._apply_pending()
                if self._fusable():
                    per_control = self._steps_per(self.controller.sample_time_s)
                    samples = min(self._steps_to_sample // per_control,
                                  math.ceil(steps_left / per_control))
                    if samples > 0:
                        if not self._advance_pid_fused(samples):
                            break
                        continue
                self._control_step()
            chunk = min(self._steps_to_control, self._steps_to_sample, steps_left)
            pos = self.plant.advance(self._level, chunk, *self._no_record())
            if not self._after_chunk(pos, chunk):
                break
        return self.t_s

    def _no_record(self) -> tuple:
        """Record buffers with no rows (the live loop samples the state itself)."""
        cols = 3 + self.plant.n_chambers + self.plant.n_lines
        return np.zeros((0, cols)), np.zeros(0, dtype=np.int64), 0, 1

    def _control_step(self) -> None:
        """One call of the controller's ``step``; its level applies until the next."""
        n_levels = self.plant.levels.count
        t0 = time.perf_counter()
        level = int(self.controller.step(self.t_s, self.plant.state, self.reference))
        self._record_solve_time(time.perf_counter() - t0)
        if not 1 <= level <= n_levels:
            raise ValueError(f"controller returned level {level}, allowed 1..{n_levels}")
        self._level = level
        self._steps_to_control = self._steps_per(self.controller.sample_time_s)

    def _after_chunk(self, pos: int, steps: int) -> bool:
        """Book ``steps`` plant steps; False when the load left the stroke."""
        if pos < 0:
            self.status = "stroke_exceeded"
            self.message = (f"the load left the stroke (abs(x) <= "
                            f"{self.config.system.stroke_limit_m} m) at t = "
                            f"{self.t_s:.2f} s; press reset")
            self._record_sample()
            return False
        self._steps_to_control = max(self._steps_to_control - steps, 0)
        self._steps_to_sample -= steps
        if self._steps_to_sample == 0:
            self._record_sample()
            self._steps_to_sample = self._per_sample
        return True

    def _fusable(self) -> bool:
        return self.fused and type(self.controller) is PidFsa

    def _advance_pid_fused(self, samples: int) -> bool:
        """``samples`` PID+FSA samples in one numba call (``simulate``'s fused kernel,
        the same code as ``PidFsa.step``); the solve time booked is per sample."""
        ctrl, plant = self.controller, self.plant
        per_control = self._steps_per(ctrl.sample_time_s)
        k0 = ctrl.steps % ctrl.fsa_every          # keeps the FSA on its period
        times = self._controller_t0_s + (ctrl.steps + np.arange(samples)) * ctrl.sample_time_s
        x_ref = np.empty(k0 + samples)
        x_ref[k0:] = self.reference.sample(times)[0]
        level_box = np.array([ctrl.level_index], dtype=np.int64)
        rec, rec_levels, rec_pos, stride = self._no_record()
        t0 = time.perf_counter()
        args = (plant.kernel, k0, k0 + samples, plant.s, plant.u, plant.shifting,
                plant.current, plant.ledger, ctrl.memory, level_box, x_ref, ctrl.gains,
                ctrl.w4, ctrl.fsa_every, per_control, stride, rec, rec_levels, rec_pos,
                *plant.kernel_params(), plant.levels.forces_n)
        pos = run_pid_block(*args)
        self._record_solve_time((time.perf_counter() - t0) / samples)
        ctrl.steps += samples
        ctrl.level_index = int(level_box[0])
        self._level = ctrl.level_index + 1
        return self._after_chunk(pos, samples * per_control)

    def _record_solve_time(self, seconds: float) -> None:
        self._solve_times[self._n_solve % len(self._solve_times)] = seconds
        self._n_solve += 1
        self._solve_max = max(self._solve_max, seconds)

    def _record_sample(self) -> None:
        s = self.plant.state
        t = self.t_s
        x_ref = float(self.reference.sample(t)[0][0])
        err = x_ref - s.x_m
        self._sum_e2 += err * err
        self._n_e += 1
        self._e_max = max(self._e_max, abs(err))
        energy = self._net_energy_j()
        power = (energy - self._last_energy_j) / self.sample_period_s if self._n_e > 1 else 0.0
        self._last_energy_j = energy
        row = np.concatenate([[t, s.x_m, x_ref, s.level, power, energy], s.pressures_pa])
        self.window.push(row)

    # -- reading --------------------------------------------------------------------

    def metrics(self) -> LiveMetrics:
        """The running metrics since the last reset."""
        n = min(self._n_solve, len(self._solve_times))
        times = self._solve_times[:n]
        t = max(self.t_s, 1e-9)
        energy = self._net_energy_j()
        return LiveMetrics(
            e_rms_mm=1e3 * math.sqrt(self._sum_e2 / max(self._n_e, 1)),
            e_max_mm=1e3 * self._e_max, p_used_kw=energy / t * 1e-3,
            e_used_kj=energy * 1e-3, n_shift=self._shift_offset + int(self.plant.current[1]),
            solve_time_last_s=float(self._solve_times[(self._n_solve - 1) % n]) if n else 0.0,
            solve_time_mean_s=float(times.mean()) if n else 0.0,
            solve_time_max_s=self._solve_max)

    def frame(self) -> LiveFrame:
        """A snapshot of the present state for the scene and panels."""
        s = self.plant.state
        return LiveFrame(
            t_s=self.t_s, x_m=s.x_m, x_ref_m=float(self.reference.sample(self.t_s)[0][0]),
            v_m_s=s.v_m_s, level=s.level, force_n=float(
                np.dot(self.plant.dirs * self.plant.areas, s.pressures_pa)),
            pressures_pa=s.pressures_pa, valve_openings=self.plant.u.copy(),
            metrics=self.metrics(), config=self.config, status=self.status,
            message=self.message, settings_version=self.applied_version)

    def history(self) -> dict[str, np.ndarray]:
        """The sliding window: ``t_s``, ``x_m``, ``x_ref_m``, ``level``, ``power_w``,
        ``energy_j`` and ``p{i}_pa`` per chamber, oldest first."""
        rows = self.window.ordered()
        out = {name: rows[:, k] for k, name in enumerate(
            ("t_s", "x_m", "x_ref_m", "level", "power_w", "energy_j"))}
        for i in range(self.window.n_chambers):
            out[f"p{i + 1}_pa"] = rows[:, 6 + i]
        return out


def _changed_fields(old, new) -> set[str]:
    a, b = old.model_dump(), new.model_dump()
    return {k for k in a.keys() | b.keys() if a.get(k) != b.get(k)}
