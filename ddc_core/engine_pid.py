"""The fused PID+FSA path of :class:`~ddc_core.engine.ClosedLoop`.

The built-in PID+FSA runs at 1 ms, too often for a Python loop to reach thousands of
times real time, so its samples run inside one numba kernel that calls the very same
``pid_update``/``fsa_select``/plant kernels as ``PidFsa.step`` (a test checks that both
paths give the same run). Only the engine calls this module.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from . import levels, measurement, plant_kernels
from .controllers import pid
from .controllers.base import Controller
from .controllers.pid import PidFsa, fsa_select, pid_update
from .measurement import Sensor, sensor_seen, sensor_take
from .numba_cache import drop_stale
from .plant_kernels import _BETA, _L0, _VD, advance_hydraulic, advance_ideal
from .plants import Plant

__all__ = ["is_fusable", "run_fused_samples"]


@numba.njit(cache=True)
def _pid_decide(
    k, s, memory, level_box, x_ref, gains, w4, fsa_every, sc, areas, dirs, level_p, forces
):
    """PID sample ``k`` and, when due, the FSA; the chosen level lands in ``level_box[0]``."""
    f_ref = pid_update(memory, x_ref[k] - s[0], gains, forces[0], forces[-1])
    if k % fsa_every == 0:
        level_box[0] = fsa_select(
            f_ref, level_box[0], s[0], w4, forces, level_p, areas, dirs, sc[_VD], sc[_L0], sc[_BETA]
        )


@numba.njit(cache=True, inline="always")
def _pid_samples(
    advance,
    k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref, gains, w4, fsa_every,
    plant_steps, stride, rec, rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
    level_lines, forces, reading,
):  # fmt: skip
    """PID samples ``k0..k1-1`` with FSA and the plant's ``advance`` kernel in one loop.

    ``reading`` is ``(model_sc, model_level_p, sensed, sensor_state, history,
    sensor_params, noise)``: the PID+FSA decides with the controller's own model
    (``model_sc``'s volumes and bulk modulus, ``model_level_p``) on the plant's position
    or, when ``sensed``, on the one the sensor measured; the sensor then takes every row
    the plant records (its noise from ``noise``, in order), as
    :meth:`~ddc_core.measurement.Sensor.feed` does on the step-by-step path. numba
    inlines this loop into each plant's kernel below, so ``advance`` is fixed at compile
    time (one tuple for the reading keeps the call under CPython's 30 positional
    arguments, past which numba cannot inline it).
    """
    model_sc, model_level_p, sensed, sensor_state, history, sensor_params, noise = reading
    seen = np.empty(1)
    taken = 0
    for k in range(k0, k1):
        seen[0] = history[sensor_seen(sensor_state, history), 0] if sensed else s[0]
        _pid_decide(
            k,
            seen,
            memory,
            level_box,
            x_ref,
            gains,
            w4,
            fsa_every,
            model_sc,
            areas,
            dirs,
            model_level_p,
            forces,
        )
        start = rec_pos
        rec_pos = advance(
            s,
            u,
            shifting,
            current,
            ledger,
            level_box[0],
            plant_steps,
            stride,
            rec,
            rec_levels,
            rec_pos,
            sc,
            ad,
            bd,
            areas,
            dirs,
            line_p,
            level_p,
            level_lines,
        )
        if sensed:
            end = rec_pos if rec_pos >= 0 else -1 - rec_pos
            for r in range(start, end):
                x, v = rec[r, 0], rec[r, 1]
                sensor_take(sensor_state, history, sensor_params, x, v, noise[taken])
                taken += 1
        if rec_pos < 0:
            return rec_pos
    return rec_pos


# One cached kernel per plant around the one inlined loop, rather than one kernel taking
# the plant kernel as an argument: numba cannot cache a kernel with a function argument
# (it recompiled it in every new process), and a flag would compile both plants on a
# cold start.
@numba.njit(cache=True)
def _pid_block_ideal(
    k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref, gains, w4, fsa_every,
    plant_steps, stride, rec, rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
    level_lines, forces, model_sc, model_level_p, sensed, sensor_state, history,
    sensor_params, noise,
):  # fmt: skip
    """:func:`_pid_samples` with the ideal (and lag) plant."""
    return _pid_samples(
        advance_ideal,
        k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref, gains, w4, fsa_every,
        plant_steps, stride, rec, rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
        level_lines, forces,
        (model_sc, model_level_p, sensed, sensor_state, history, sensor_params, noise),
    )  # fmt: skip


@numba.njit(cache=True)
def _pid_block_hydraulic(
    k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref, gains, w4, fsa_every,
    plant_steps, stride, rec, rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
    level_lines, forces, model_sc, model_level_p, sensed, sensor_state, history,
    sensor_params, noise,
):  # fmt: skip
    """:func:`_pid_samples` with the hydraulic plant."""
    return _pid_samples(
        advance_hydraulic,
        k0, k1, s, u, shifting, current, ledger, memory, level_box, x_ref, gains, w4, fsa_every,
        plant_steps, stride, rec, rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
        level_lines, forces,
        (model_sc, model_level_p, sensed, sensor_state, history, sensor_params, noise),
    )  # fmt: skip


_PID_BLOCKS: dict[Any, Any] = {
    advance_ideal: _pid_block_ideal,
    advance_hydraulic: _pid_block_hydraulic,
}


def is_fusable(controller: Controller) -> bool:
    """Whether ``controller`` is the built-in PID+FSA, whose loop can run fused."""
    return type(controller) is PidFsa


_NO_SENSOR = (np.zeros(3), np.zeros((1, 2)), np.zeros(5), np.zeros(0))


def run_fused_samples(
    ctrl: PidFsa,
    plant: Plant,
    x_ref: np.ndarray,
    plant_steps: int,
    stride: int,
    rec: np.ndarray,
    rec_levels: np.ndarray,
    rec_pos: int,
    sensor: Sensor | None = None,
) -> tuple[int, int]:
    """Run ``len(x_ref)`` PID+FSA samples of ``plant_steps`` plant steps in one kernel.

    ``x_ref`` holds the reference at each sample; rows are recorded as by
    :meth:`Plant.advance`. The controller's sample counter and level move on as
    ``PidFsa.step`` would move them. With a ``sensor`` the PID+FSA decides on the
    measured position with its own (nominal) model's volumes, bulk modulus and level
    pressures, and the sensor takes every recorded row.

    Returns
    -------
    tuple of int
        The kernel's next free row (negative past the stroke, as :meth:`Plant.advance`)
        and the number of samples begun.
    """
    samples = len(x_ref)
    k0 = ctrl.steps % ctrl.fsa_every  # keeps the FSA on its period
    padded = np.empty(k0 + samples)
    padded[k0:] = x_ref
    level_box = np.array([ctrl.level_index], dtype=np.int64)
    if sensor is None:
        model_sc, model_level_p, sensor_arrays = plant.sc, plant.level_p, _NO_SENSOR
    else:
        model_sc = plant.sc.copy()
        system = ctrl.system
        model_sc[[_VD, _L0, _BETA]] = [
            system.dead_volume_m3,
            system.half_length_m,
            system.bulk_modulus_pa,
        ]
        model_level_p = ctrl.level_p
        noise = sensor.noise(sensor.count, samples * plant_steps // stride + 2)
        sensor_arrays = (sensor.state, sensor.history, sensor.params, noise)
    steps_before = plant.steps
    kernel: Any = _PID_BLOCKS[plant.kernel]  # numba's Dispatcher is not typed for 34 arguments
    pos = kernel(
        k0,
        k0 + samples,
        plant.s,
        plant.u,
        plant.shifting,
        plant.current,
        plant.ledger,
        ctrl.memory,
        level_box,
        padded,
        ctrl.gains,
        ctrl.w4,
        ctrl.fsa_every,
        plant_steps,
        stride,
        rec,
        rec_levels,
        rec_pos,
        *plant.kernel_params(),
        ctrl.forces,
        model_sc,
        model_level_p,
        sensor is not None,
        *sensor_arrays,
    )
    begun = -(-(plant.steps - steps_before) // plant_steps)
    ctrl.steps += begun
    ctrl.level_index = int(level_box[0])
    return pos, begun


# The fused kernels inline the plant, PID, FSA and sensor kernels of other modules.
drop_stale(_PID_BLOCKS.values(), [levels, plant_kernels, pid, measurement])
drop_stale([fsa_select], [levels])
