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

from . import levels, plant_kernels
from .controllers import pid
from .controllers.base import Controller
from .controllers.pid import PidFsa, fsa_select, pid_update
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


# One fused kernel per plant rather than one taking the plant kernel as an argument:
# numba cannot cache a kernel with a function argument (it recompiled it in every new
# process), and a flag would compile both plants on a cold start.
@numba.njit(cache=True)
def _pid_block_ideal(
    k0,
    k1,
    s,
    u,
    shifting,
    current,
    ledger,
    memory,
    level_box,
    x_ref,
    gains,
    w4,
    fsa_every,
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
    forces,
):
    """PID samples ``k0..k1-1`` with FSA and the ideal plant in one kernel."""
    for k in range(k0, k1):
        _pid_decide(
            k, s, memory, level_box, x_ref, gains, w4, fsa_every, sc, areas, dirs, level_p, forces
        )
        rec_pos = advance_ideal(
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
        if rec_pos < 0:
            return rec_pos
    return rec_pos


@numba.njit(cache=True)
def _pid_block_hydraulic(
    k0,
    k1,
    s,
    u,
    shifting,
    current,
    ledger,
    memory,
    level_box,
    x_ref,
    gains,
    w4,
    fsa_every,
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
    forces,
):
    """PID samples ``k0..k1-1`` with FSA and the hydraulic plant in one kernel."""
    for k in range(k0, k1):
        _pid_decide(
            k, s, memory, level_box, x_ref, gains, w4, fsa_every, sc, areas, dirs, level_p, forces
        )
        rec_pos = advance_hydraulic(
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
        if rec_pos < 0:
            return rec_pos
    return rec_pos


_PID_BLOCKS: dict[Any, Any] = {
    advance_ideal: _pid_block_ideal,
    advance_hydraulic: _pid_block_hydraulic,
}


def is_fusable(controller: Controller) -> bool:
    """Whether ``controller`` is the built-in PID+FSA, whose loop can run fused."""
    return type(controller) is PidFsa


def run_fused_samples(
    ctrl: PidFsa,
    plant: Plant,
    x_ref: np.ndarray,
    plant_steps: int,
    stride: int,
    rec: np.ndarray,
    rec_levels: np.ndarray,
    rec_pos: int,
) -> tuple[int, int]:
    """Run ``len(x_ref)`` PID+FSA samples of ``plant_steps`` plant steps in one kernel.

    ``x_ref`` holds the reference at each sample; rows are recorded as by
    :meth:`Plant.advance`. The controller's sample counter and level move on as
    ``PidFsa.step`` would move them.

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
    steps_before = plant.steps
    pos = _PID_BLOCKS[plant.kernel](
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
    )
    begun = -(-(plant.steps - steps_before) // plant_steps)
    ctrl.steps += begun
    ctrl.level_index = int(level_box[0])
    return pos, begun


# The fused kernels inline the plant, PID and FSA kernels of other modules.
drop_stale(_PID_BLOCKS.values(), [levels, plant_kernels, pid])
drop_stale([fsa_select], [levels])
