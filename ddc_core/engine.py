"""The closed loop: one engine for batch runs and the live dashboard.

A :class:`ClosedLoop` holds a plant, a controller and a reference. ``advance(until)``
calls the controller once every sample time and the plant kernels in between, hands
the recorded samples to a recorder (every sample for a batch run, a sliding window for
the live dashboard) and keeps the error sums that :func:`~ddc_core.metrics.compute_metrics`
turns into metrics. ``apply(config)`` retunes it while it runs. The built-in PID+FSA
runs its samples fused in one numba kernel (:mod:`ddc_core.engine_pid`); every other
controller is called through ``step``. Splitting a run into ``advance`` calls, or plant
steps into kernel calls, changes no number: a run is deterministic bit for bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import cast

import numpy as np

from .config import SimulationConfig
from .controllers.base import Controller, ControlSetup, Reference
from .controllers.pid import PidFsa
from .engine_pid import is_fusable, run_fused_samples
from .engine_record import FullRecorder, Recorder
from .faults import Actuator, FaultAware
from .levels import ForceLevels
from .measurement import Sensor
from .metrics import ErrorStats, Metrics, compute_metrics
from .plants import Plant, PlantState
from .status import RunStatus
from .trajectory import Trajectory

__all__ = ["ClosedLoop", "build_controller", "RECORD_PERIOD_S"]

RECORD_PERIOD_S = 1e-3
# Wall time one kernel call aims at, so that a stop or a wall budget lands soon.
_CALL_WALL_S = 0.02
_SCRATCH_ROWS = 4096
_FIRST_CALL_STEPS = 1000  # until a call has been timed
_MAX_CALL_STEPS = 1 << 24

ControllerFactory = Callable[[SimulationConfig], Controller]
RecorderFactory = Callable[[SimulationConfig], Recorder]


def build_controller(config: SimulationConfig) -> Controller:
    """The controller object that ``config.controller`` describes."""
    if config.controller.kind == "pid":
        return PidFsa(config.controller)
    from .controllers.mpc import Mpc

    return Mpc(config.controller)


def _full_recorder(config: SimulationConfig) -> Recorder:
    return FullRecorder()


class ClosedLoop:
    """A plant, its controller and a reference, advanced on demand.

    Parameters
    ----------
    config : SimulationConfig
        System, plant, controller, trajectory, duration and start level.
    controller : Controller, optional
        A controller object; by default ``controller_factory(config)``.
    reference : Reference, optional
        The position reference; by default the config's :class:`Trajectory`.
    recorder_factory : callable
        Builds the recorder for a config (every sample by default).
    controller_factory : callable
        Builds a controller when a config change needs a new one.
    fused : bool
        Let the built-in PID+FSA run its samples in one numba kernel (same numbers).
    endless : bool
        Run without end (live); otherwise the run ends at ``duration_s`` (by default the
        trajectory's length) with status ``completed``.
    record_period_s : float
        Time between recorded samples, rounded to whole plant steps.
    """

    def __init__(
        self,
        config: SimulationConfig,
        controller: Controller | None = None,
        reference: Reference | None = None,
        *,
        recorder_factory: RecorderFactory = _full_recorder,
        controller_factory: ControllerFactory = build_controller,
        fused: bool = True,
        endless: bool = False,
        record_period_s: float = RECORD_PERIOD_S,
    ):
        self.controller_factory = controller_factory
        self.recorder_factory = recorder_factory
        self.fused = fused
        self.endless = endless
        self.record_period_s = record_period_s
        self._start(config, reference, controller)

    # -- building -------------------------------------------------------------------

    def _start(
        self, config: SimulationConfig, reference: Reference | None, controller: Controller | None
    ) -> None:
        """Put the load at rest at the reference start with the start level, t = 0."""
        self.config = config
        self.reference = reference if reference is not None else Trajectory(config.trajectory)
        self._set_end()
        self.plant = Plant(
            config.plant_system,
            config.plant.kind,
            config.plant.resolved_step_s,
            config.plant.tau_f_s,
        )
        levels = self.plant.levels
        # The controllers know the nominal system's levels, whatever the plant's truth.
        self.model_levels = (
            levels if config.truth is None else ForceLevels.from_system(config.system)
        )
        self.initial_level = config.initial_level or levels.nearest_zero_level()
        self.x0_m = float(self.reference.sample(0.0)[0][0])
        # An ideal sensor reads the plant's state exactly.
        self.sensor = Sensor(config.sensor, self.x0_m) if config.sensed else None
        self.actuator = None
        if config.truth is not None or config.fault is not None:
            self.actuator = Actuator(self.model_levels, levels, config.fault)
        self.plant.reset(self.initial_level, self.x0_m)
        self.t_base_s = 0.0
        self.status = RunStatus.RUNNING
        self._error = ""
        self.controller_steps = 0
        self.errors = ErrorStats()
        self.recorder = self.recorder_factory(config)
        self._new_record_buffer()
        if math.isfinite(self.end_t_s):
            self.recorder.reserve(1 + self._steps_until(self.end_t_s) // self._stride)
        p = self.plant
        first = np.concatenate(
            [
                [self.x0_m, 0.0, levels.force(self.initial_level)],
                p.level_p[self.initial_level - 1],
                np.zeros(p.n_lines),
            ]
        )
        self.recorder.add(
            np.zeros(1), np.array([self.x0_m]), first[None, :], np.array([self.initial_level])
        )
        self._install(controller if controller is not None else self.controller_factory(config))

    def _set_end(self) -> None:
        if self.endless:
            self.end_t_s = math.inf
        else:
            self.end_t_s = self.config.duration_s or Trajectory(self.config.trajectory).duration_s

    def _install(self, controller: Controller) -> None:
        """Hand ``controller`` the loop; it decides at the next plant step."""
        controller.reset(ControlSetup(self.config.system, self.model_levels, self._seen_state()))
        self.controller = controller
        self._controller_t0_s = self.t_s
        self._per_control = self._steps_per(controller.sample_time_s)
        self._steps_to_control = 0
        self._level = self.plant.state.level

    def _new_record_buffer(self) -> None:
        self._stride = self._steps_per(self.record_period_s)
        self._dt_rec = self._stride * self.plant.step_s
        cols = 3 + self.plant.n_chambers + self.plant.n_lines
        self._rec = np.zeros((_SCRATCH_ROWS, cols))
        self._rec_levels = np.zeros(_SCRATCH_ROWS, dtype=np.int64)
        self._rec_x_ref = np.zeros(_SCRATCH_ROWS)
        self._max_steps = _FIRST_CALL_STEPS  # a new plant: its speed is still to measure
        self._rec_pos = 0  # the next row the kernels write
        self._handed = 0  # rows already handed to the recorder
        self._plant_rows = 0  # rows of this plant before the buffer's first

    def _steps_per(self, period_s: float) -> int:
        return max(1, int(round(period_s / self.plant.step_s)))

    # -- retuning -------------------------------------------------------------------

    def apply(self, new: SimulationConfig, reference: Reference | None = None) -> None:
        """Run on with ``new`` settings from the present time.

        A field in the controller config's ``live_fields`` goes through the controller's
        ``update``; another controller change builds a new controller; a plant change
        builds a new plant at the present position, velocity and level (energy and shift
        counts carry on) and a new controller; a trajectory change takes ``reference``
        (by default the new :class:`Trajectory`); a system change restarts at t = 0.
        """
        old = self.config
        if new == old:
            return
        self._hand_over()
        if _model_and_truth(new) != _model_and_truth(old):
            self._start(new, reference, None)
            return
        plant_changed = new.plant != old.plant
        self.config = new
        self._set_end()
        if plant_changed:
            self._swap_plant()
        if reference is not None or new.trajectory != old.trajectory:
            self.reference = reference if reference is not None else Trajectory(new.trajectory)
        if not plant_changed and new.controller == old.controller:
            return
        changed = _changed_fields(old.controller.model_dump(), new.controller.model_dump())
        with self._controller_errors("retuning"):
            if (
                not plant_changed
                and old.controller.kind == new.controller.kind
                and changed <= new.controller.live_fields
            ):
                self.controller.update(**{f: getattr(new.controller, f) for f in changed})
            else:
                self._install(self.controller_factory(new))

    def _swap_plant(self) -> None:
        self._flush()
        old = self.plant
        state = old.state
        self.t_base_s = self.t_s
        plant = Plant(
            self.config.plant_system,
            self.config.plant.kind,
            self.config.plant.resolved_step_s,
            self.config.plant.tau_f_s,
        )
        plant.reset(state.level, state.x_m, state.v_m_s)
        plant.take_over_counters(old)
        self.plant = plant
        self._new_record_buffer()

    # -- stepping -------------------------------------------------------------------

    @property
    def t_s(self) -> float:
        """Simulation time."""
        return self.t_base_s + self.plant.steps * self.plant.step_s

    def advance(
        self,
        until_t_s: float,
        should_stop: Callable[[], bool] | None = None,
        wall_budget_s: float | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> float:
        """Step until simulation time ``until_t_s``, the end, or an early stop.

        Parameters
        ----------
        until_t_s : float
            Where to stop; rounded up to a whole plant step (to a whole PID sample on
            the fused path, except at the run's end).
        should_stop : callable, optional
            Polled between kernel calls (each sized to about 20 ms of wall time);
            True ends the run with status ``cancelled``.
        wall_budget_s : float, optional
            Return (still running) once this much wall time is spent.
        progress : callable, optional
            Called with the simulation time after each kernel call.

        Returns
        -------
        float
            The simulation time reached.
        """
        target = min(until_t_s, self.end_t_s)
        if not math.isfinite(target):
            raise ValueError(f"until_t_s: must be finite for an endless run, got {until_t_s}")
        wall_end = None if wall_budget_s is None else time.perf_counter() + wall_budget_s
        to_end = target >= self.end_t_s
        try:
            while self.status is RunStatus.RUNNING:
                left = self._steps_until(target)
                if left <= 0:
                    if to_end:
                        self.status = RunStatus.COMPLETED
                    break
                if should_stop is not None and should_stop():
                    self.status = RunStatus.CANCELLED
                    break
                if wall_end is not None and time.perf_counter() > wall_end:
                    break
                if self._steps_to_control == 0:
                    if self._fusable():
                        self._fused_samples(left, to_end)
                    else:
                        self._control_step()
                        self._hold(min(self._steps_to_control, left))
                else:
                    self._hold(min(self._steps_to_control, left))
                if progress is not None:
                    progress(self.t_s)
        finally:
            self._hand_over()
        return self.t_s

    def _steps_until(self, t_s: float) -> int:
        n = (t_s - self.t_base_s) / self.plant.step_s
        k = round(n)
        return (k if abs(n - k) < 1e-6 else math.ceil(n)) - self.plant.steps

    def _fusable(self) -> bool:
        return (
            self.fused
            and self._fusable_sensor_and_truth()
            and is_fusable(self.controller)
            and self._per_control <= min(self._max_steps, _SCRATCH_ROWS * self._stride // 2)
        )

    def _fusable_sensor_and_truth(self) -> bool:
        """The fused kernel reads the sensor and runs a truth that keeps the level
        numbers; a fault needs the step-by-step path."""
        truth = self.config.truth
        return self.config.fault is None and (truth is None or truth.line_pressures_pa is None)

    def _control_step(self) -> None:
        """One call of the controller's ``step``; its level applies until the next."""
        n_levels = self.plant.levels.count
        t0 = time.perf_counter()
        actuator, t_s = self.actuator, self.t_s
        with self._controller_errors("step"):
            if actuator is not None and actuator.learns(t_s):
                if not isinstance(self.controller, FaultAware):
                    assert actuator.known_valve is not None
                    self._install(FaultAware(self.controller, actuator.known_valve))
            level = int(self.controller.step(t_s, self._seen_state(), self.reference))
            if not 1 <= level <= n_levels:
                raise ValueError(f"controller returned level {level}, allowed 1..{n_levels}")
        self.recorder.add_step_time(time.perf_counter() - t0)
        self.controller_steps += 1
        if actuator is not None:
            level = actuator.to_plant(level, self.plant.state.level, t_s)
        self._level = level
        self._steps_to_control = self._per_control

    def _seen_state(self) -> PlantState:
        """The state as the controllers see it: measured, with their level number."""
        state = self.plant.state
        level = state.level if self.actuator is None else self.actuator.to_model(state.level)
        if self.sensor is not None:
            return self.sensor.measured(state, level)
        if level != state.level:
            return PlantState(state.x_m, state.v_m_s, state.pressures_pa, level)
        return state

    @contextmanager
    def _controller_errors(self, what: str) -> Iterator[None]:
        """Let an error of the controller end the run with status ``error``, and raise it."""
        try:
            yield
        except Exception as exc:
            self.status = RunStatus.ERROR
            self._error = f"controller error ({what}) at t = {self.t_s:.3f} s: {exc!r}"
            raise

    def _room_steps(self, need: int) -> int:
        """Plant steps whose recorded rows still fit the record buffer; it is flushed
        first when fewer than ``need`` would."""
        phase = self.plant.steps % self._stride
        room = (_SCRATCH_ROWS - self._rec_pos + 1) * self._stride - phase - 1
        if room < need:
            self._flush()
            room = (_SCRATCH_ROWS + 1) * self._stride - phase - 1
        return room

    def _hold(self, n_steps: int) -> None:
        """Apply the present level for up to ``n_steps`` plant steps (one kernel call)."""
        n = max(1, min(n_steps, self._max_steps, self._room_steps(self._stride)))
        t0 = time.perf_counter()
        pos = self.plant.advance(
            self._level, n, self._rec, self._rec_levels, self._rec_pos, self._stride
        )
        self._steps_to_control -= n
        self._after_kernel(pos, n, time.perf_counter() - t0)

    def _fused_samples(self, left: int, to_end: bool) -> None:
        """Whole PID+FSA samples in one kernel call; at the run's end a last one cut short."""
        per = self._per_control
        limit = max(1, min(self._max_steps, self._room_steps(per)) // per)
        if left >= per:
            samples, steps = min(left // per, limit), per
        else:
            samples, steps = 1, (left if to_end else per)
        ctrl = cast(PidFsa, self.controller)
        times = self._controller_t0_s + (ctrl.steps + np.arange(samples)) * ctrl.sample_time_s
        x_ref = self.reference.sample(times)[0]
        t0 = time.perf_counter()
        rest = (x_ref, steps, self._stride, self._rec, self._rec_levels, self._rec_pos)
        pos, begun = run_fused_samples(ctrl, self.plant, *rest, sensor=self.sensor)
        wall = time.perf_counter() - t0
        self.recorder.add_step_time(wall / samples)
        self.controller_steps += begun
        self._level = ctrl.level_index + 1
        self._after_kernel(pos, samples * steps, wall, sensed=True)

    def _after_kernel(self, pos: int, steps: int, wall_s: float, sensed: bool = False) -> None:
        """Book a kernel call: the record position, the stroke check, the sensor's samples,
        the call size."""
        start = self._rec_pos
        if pos < 0:
            self._rec_pos = -1 - pos
            self.status = RunStatus.STROKE_EXCEEDED
        else:
            self._rec_pos = pos
        if self.sensor is not None and not sensed:  # the fused kernel has fed it
            rows = self._rec[start : self._rec_pos]
            self.sensor.feed(rows[:, 0], rows[:, 1])
        if wall_s > 1e-5:  # size the next call to about _CALL_WALL_S of wall time
            fit = int(steps / wall_s * _CALL_WALL_S)
            self._max_steps = max(1, min(fit, 4 * self._max_steps))
        elif steps >= self._max_steps:
            self._max_steps = min(2 * self._max_steps, _MAX_CALL_STEPS)

    def _hand_over(self) -> None:
        """Hand the rows written since the last call, with times and reference, to the
        recorder."""
        r0, r1 = self._handed, self._rec_pos
        if r1 == r0:
            return
        t = self.t_base_s + (self._plant_rows + np.arange(r0, r1) + 1) * self._dt_rec
        x_ref = self.reference.sample(t)[0]
        self._rec_x_ref[r0:r1] = x_ref
        self.recorder.add(t, x_ref, self._rec[r0:r1], self._rec_levels[r0:r1])
        self._handed = r1

    def _buffer_errors(self) -> np.ndarray:
        rows = self._rec_pos
        return self._rec_x_ref[:rows] - self._rec[:rows, 0]

    def _flush(self) -> None:
        """Book the buffer's errors and empty it. The buffer fills at fixed rows, so a run
        sums its errors in the same blocks however its ``advance`` calls fall."""
        self._hand_over()
        self.errors.add(self._buffer_errors())
        self._plant_rows += self._rec_pos
        self._rec_pos = self._handed = 0

    # -- reading --------------------------------------------------------------------

    @property
    def record_interval_s(self) -> float:
        """Time between recorded samples (the record period in whole plant steps)."""
        return self._dt_rec

    @property
    def message(self) -> str:
        """How the run stands, in words."""
        t = self.t_s
        if self.status is RunStatus.COMPLETED:
            return f"simulated {t:g} s"
        if self.status is RunStatus.CANCELLED:
            return f"cancelled after {t:g} s"
        if self.status is RunStatus.STROKE_EXCEEDED:
            return (
                f"left the stroke (abs(x) <= {self.config.system.stroke_limit_m} m) "
                f"at t = {t:.3f} s"
            )
        if self.status is RunStatus.ERROR:
            return self._error
        return f"running at t = {t:.3f} s"

    def metrics(self, wall_time_s: float = 0.0) -> Metrics:
        """The metrics of the run so far (``wall_time_s``: what it cost, for the rate)."""
        self._hand_over()
        errors = self.errors.plus(self._buffer_errors())
        return compute_metrics(
            self.plant,
            errors,
            self.t_s,
            self.controller_steps,
            self.recorder.step_times(),
            wall_time_s,
            self.controller.stats(),
        )


def _model_and_truth(config: SimulationConfig) -> tuple:
    """The fields whose change restarts a run at t = 0."""
    return (config.system, config.truth, config.sensor, config.fault)


def _changed_fields(old: dict, new: dict) -> set[str]:
    return {k for k in old.keys() | new.keys() if old.get(k) != new.get(k)}
