"""The simulation loop: controller every T_s, plant sub-steps, recording and metrics.

``simulate(config)`` is deterministic: the same config gives the same result bit for
bit. The built-in PID+FSA runs at 1 ms, too often for a Python loop to reach thousands
of times real time, so by default its loop runs inside one numba kernel that calls the
very same ``pid_update``/``fsa_select``/plant kernels as ``PidFsa.step``; a test checks
that both paths give the same run. Every other controller goes through ``step``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numba
import numpy as np

from . import plants
from .config import SimulationConfig
from .controllers import pid
from .controllers.base import Controller
from .controllers.pid import PidFsa, fsa_select, pid_update
from .metrics import compute_metrics
from .plants import _BETA, _L0, _VD, Plant, advance_hydraulic, advance_ideal
from .results import SimulationResult
from .trajectory import Trajectory

__all__ = ["simulate", "build_controller", "run_pid_block", "RECORD_PERIOD_S"]

RECORD_PERIOD_S = 1e-3
ProgressCallback = Callable[[float], None]


def build_controller(config: SimulationConfig) -> Controller:
    """The controller object that ``config.controller`` describes."""
    kind = config.controller.kind
    if kind == "pid":
        return PidFsa(config.controller)
    from .controllers.mpc import Mpc

    return Mpc(config.controller)


def record_stride(step_s: float) -> int:
    """Plant steps per recorded row: about 1 ms, at least one step."""
    return max(1, int(round(RECORD_PERIOD_S / step_s)))


@numba.njit(cache=True)
def _pid_decide(k, s, memory, level_box, x_ref, gains, w4, fsa_every, sc, areas, dirs,
                level_p, forces):
    """PID sample ``k`` and, when due, the FSA; the chosen level lands in ``level_box[0]``."""
    f_ref = pid_update(memory, x_ref[k] - s[0], gains, forces[0], forces[-1])
    if k % fsa_every == 0:
        level_box[0] = fsa_select(f_ref, level_box[0], s[0], w4, forces, level_p, areas, dirs,
                                  sc[_VD], sc[_L0], sc[_BETA])


# One fused kernel per plant rather than one taking the plant kernel as an argument:
# numba cannot cache a kernel with a function argument (it recompiled it, about 1 s, in
# every new process), and a flag would compile both plants on a cold start.
@numba.njit(cache=True)
def _pid_block_ideal(k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref,
                     gains, w4, fsa_every, plant_steps, stride, rec, rec_levels, rec_pos, sc,
                     ad, bd, areas, dirs, line_p, level_p, level_lines, forces):
    """PID samples ``k0..k1-1`` with FSA and the ideal plant in one kernel."""
    for k in range(k0, k1):
        _pid_decide(k, s, memory, level_box, x_ref, gains, w4, fsa_every, sc, areas, dirs,
                    level_p, forces)
        rec_pos = advance_ideal(s, u, shifting, current, ledger, level_box[0], plant_steps,
                                stride, rec, rec_levels, rec_pos, sc, ad, bd, areas, dirs,
                                line_p, level_p, level_lines)
        if rec_pos < 0:
            return rec_pos
    return rec_pos


@numba.njit(cache=True)
def _pid_block_hydraulic(k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref,
                         gains, w4, fsa_every, plant_steps, stride, rec, rec_levels, rec_pos,
                         sc, ad, bd, areas, dirs, line_p, level_p, level_lines, forces):
    """PID samples ``k0..k1-1`` with FSA and the hydraulic plant in one kernel."""
    for k in range(k0, k1):
        _pid_decide(k, s, memory, level_box, x_ref, gains, w4, fsa_every, sc, areas, dirs,
                    level_p, forces)
        rec_pos = advance_hydraulic(s, u, shifting, current, ledger, level_box[0],
                                    plant_steps, stride, rec, rec_levels, rec_pos, sc, ad, bd,
                                    areas, dirs, line_p, level_p, level_lines)
        if rec_pos < 0:
            return rec_pos
    return rec_pos


_PID_BLOCKS = {advance_ideal: _pid_block_ideal, advance_hydraulic: _pid_block_hydraulic}


def run_pid_block(advance, k0, k1, *args):
    """Run PID samples ``k0..k1-1`` with FSA and plant in one fused kernel.

    ``advance`` is the plant's kernel (``Plant.kernel``); the arguments after ``k1`` are
    those of :func:`_pid_block_ideal`. Used by ``simulate`` and the live dashboard.
    """
    return _PID_BLOCKS[advance](k0, k1, *args)


def _drop_stale_kernel_cache(kernels, callee_modules) -> None:
    """Empty the on-disk cache of ``kernels`` when a module they call into is newer.

    numba checks a cached kernel against its own source file only, so after an edit of
    plants.py or pid.py the fused kernels would load the old machine code of the plant and
    PID they inline. (Uses numba's cache internals; where they differ, does nothing.)
    """
    newest = max(os.path.getmtime(module.__file__) for module in callee_modules)
    for kernel in kernels:
        cache = getattr(kernel, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        try:
            if index and os.path.exists(index) and os.path.getmtime(index) < newest:
                cache.flush()
        except OSError:  # a read-only cache: numba will not write to it either
            pass


_drop_stale_kernel_cache(_PID_BLOCKS.values(), [plants, pid])


class _Run:
    """The mutable state of one run: plant, record buffers and counters."""

    def __init__(self, config: SimulationConfig, controller: Controller):
        self.config = config
        self.reference = Trajectory(config.trajectory)
        self.duration_s = config.duration_s or self.reference.duration_s
        self.h = config.plant.resolved_step_s
        self.plant = Plant(config.system, config.plant.kind, self.h, config.plant.tau_f_s)
        levels = self.plant.levels
        self.initial_level = config.initial_level or levels.nearest_zero_level()
        self.x0_m = float(self.reference.sample(0.0)[0][0])
        self.plant.reset(self.initial_level, self.x0_m)
        self.controller = controller
        controller.reset(self.plant)
        self.n_plant = int(round(self.duration_s / self.h))
        self.per_control = int(round(controller.sample_time_s / self.h))
        self.stride = record_stride(self.h)
        rows = self.n_plant // self.stride
        n_cols = 3 + self.plant.n_chambers + self.plant.n_lines
        self.rec = np.zeros((rows, n_cols))
        self.rec_levels = np.zeros(rows, dtype=np.int64)
        self.rec_pos = 0
        self.done_steps = 0
        self.step_times: list[float] = []
        self.controller_steps = 0
        self.status = "completed"

    def advance(self, level: int, n_steps: int) -> bool:
        """Apply ``level`` for ``n_steps``; False once the stroke is left."""
        pos = self.plant.advance(level, n_steps, self.rec, self.rec_levels, self.rec_pos,
                                 self.stride)
        if pos < 0:
            self.rec_pos = -1 - pos
            self.done_steps = int(self.plant.current[2])
            self.status = "stroke_exceeded"
            return False
        self.rec_pos = pos
        self.done_steps += n_steps
        return True


def simulate(config: SimulationConfig, controller: Controller | None = None,
             progress: ProgressCallback | None = None,
             should_stop: Callable[[], bool] | None = None,
             fused: bool = True) -> SimulationResult:
    """Run ``config`` closed loop and return its :class:`SimulationResult`.

    Parameters
    ----------
    config : SimulationConfig
        The validated run description.
    controller : Controller, optional
        A controller object; by default the one ``config.controller`` describes.
    progress : callable, optional
        Called with the finished fraction 0..1, at most about 20 times a second.
    should_stop : callable, optional
        Polled between controller steps; returning True ends the run as "cancelled".
    fused : bool
        Let the built-in PID+FSA run its loop in one numba kernel (same numbers, faster).

    Returns
    -------
    SimulationResult
        Status, metrics and time series. A run that leaves the stroke stops there and
        says so in ``status`` and ``message``.
    """
    controller = controller if controller is not None else build_controller(config)
    run = _Run(config, controller)
    wall0 = time.perf_counter()
    reporter = _Progress(progress, run.n_plant)
    if fused and type(controller) is PidFsa:
        _run_pid_fused(run, reporter, should_stop)
    else:
        _run_generic(run, reporter, should_stop)
    wall = time.perf_counter() - wall0
    reporter.finish()
    return _finish(run, wall)


class _Progress:
    """Throttled progress reporting."""

    def __init__(self, callback: ProgressCallback | None, total_steps: int):
        self.callback = callback
        self.total = max(total_steps, 1)
        self.last = 0.0

    def __call__(self, done_steps: int) -> None:
        now = time.perf_counter()
        if self.callback is not None and now - self.last >= 0.05:
            self.last = now
            self.callback(min(done_steps / self.total, 1.0))

    def finish(self) -> None:
        if self.callback is not None:
            self.callback(1.0)


def _run_generic(run: _Run, reporter: _Progress, should_stop) -> None:
    controller = run.controller
    n_levels = run.plant.levels.count
    while run.done_steps < run.n_plant:
        if should_stop is not None and should_stop():
            run.status = "cancelled"
            return
        t = run.done_steps * run.h
        state = run.plant.state
        t0 = time.perf_counter()
        level = controller.step(t, state, run.reference)
        run.step_times.append(time.perf_counter() - t0)
        run.controller_steps += 1
        if not 1 <= int(level) <= n_levels:
            raise ValueError(f"controller returned level {level}, allowed 1..{n_levels}")
        if not run.advance(int(level), min(run.per_control, run.n_plant - run.done_steps)):
            return
        reporter(run.done_steps)


def _run_pid_fused(run: _Run, reporter: _Progress, should_stop) -> None:
    ctrl: PidFsa = run.controller
    plant = run.plant
    # Whole PID samples, then (like the generic loop) a last one cut short by the duration.
    n_full, tail_steps = divmod(run.n_plant, run.per_control)
    n_samples = n_full + (tail_steps > 0)
    times = np.arange(n_samples) * ctrl.sample_time_s
    x_ref, _ = run.reference.sample(times)
    level_box = np.array([ctrl.level_index], dtype=np.int64)
    block = max(1, int(round(1.0 / ctrl.sample_time_s)))  # one simulated second per call
    calls = [(k0, min(k0 + block, n_full), run.per_control) for k0 in range(0, n_full, block)]
    if tail_steps:
        calls.append((n_full, n_samples, tail_steps))
    for k0, k1, plant_steps in calls:
        if should_stop is not None and should_stop():
            run.status = "cancelled"
            return
        pos = run_pid_block(plant.kernel, k0, k1, plant.s, plant.u, plant.shifting,
                            plant.current, plant.ledger, ctrl.memory, level_box, x_ref,
                            ctrl.gains, ctrl.w4, ctrl.fsa_every, plant_steps, run.stride,
                            run.rec, run.rec_levels, run.rec_pos, *plant.kernel_params(),
                            plant.levels.forces_n)
        if pos < 0:
            run.rec_pos = -1 - pos
            run.done_steps = int(plant.current[2])
            run.status = "stroke_exceeded"
            run.controller_steps = -(-run.done_steps // run.per_control)
            return
        run.rec_pos = pos
        run.done_steps = int(plant.current[2])
        run.controller_steps = k1
        reporter(run.done_steps)
    ctrl.steps = n_samples
    ctrl.level_index = int(level_box[0])


def _finish(run: _Run, wall_s: float) -> SimulationResult:
    plant = run.plant
    n, m = plant.n_chambers, plant.n_lines
    rows = run.rec_pos
    dt_rec = run.stride * run.h
    t_rec = (np.arange(rows) + 1) * dt_rec
    x_ref, _ = run.reference.sample(t_rec)
    rec = run.rec[:rows]
    metrics = compute_metrics(
        plant, x_ref - rec[:, 0], run.done_steps * run.h, run.controller_steps,
        run.step_times, wall_s, run.controller.stats())
    every = max(1, int(round(1.0 / run.config.output_rate_hz / dt_rec)))
    initial = np.concatenate([[run.x0_m, 0.0, plant.levels.force(run.initial_level)],
                              plant.level_p[run.initial_level - 1], np.zeros(m)])
    table = np.vstack([initial, rec[every - 1::every]])
    levels = np.concatenate([[run.initial_level], run.rec_levels[:rows][every - 1::every]])
    t_out = np.concatenate([[0.0], t_rec[every - 1::every]])
    series = {"t_s": t_out, "x_ref_m": run.reference.sample(t_out)[0], "x_m": table[:, 0],
              "v_m_s": table[:, 1], "level": levels.astype(float), "force_n": table[:, 2]}
    for i in range(n):
        series[f"p{i + 1}_pa"] = table[:, 3 + i]
    dt_out = np.diff(t_out, prepend=0.0)
    dt_out[0] = 1.0
    for j in range(m):
        power = np.diff(table[:, 3 + n + j], prepend=0.0) / dt_out
        series[f"power{j + 1}_w"] = power
    series["power_w"] = sum(series[f"power{j + 1}_w"] for j in range(m))
    message = {
        "completed": f"simulated {metrics.simulated_s:g} s",
        "cancelled": f"cancelled after {metrics.simulated_s:g} s",
        "stroke_exceeded": (f"left the stroke (abs(x) <= {run.config.system.stroke_limit_m} m) "
                            f"at t = {metrics.simulated_s:.3f} s"),
    }[run.status]
    return SimulationResult(run.config, run.status, message, metrics, series)

