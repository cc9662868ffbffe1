"""PID position controller (eq. 19, Tab. 2) with the force shifting algorithm (eq. 21).

The PID ``Kc (Kp + Ki/s + Kd s / (tau_d s + 1))`` acts on the position error and is
discretised at its sample time (forward-Euler integral, backward-Euler filtered
derivative). Anti-windup is conditional integration: the integral is frozen while the
force reference lies outside the level range and the error would drive it further out.
Every ``fsa_period_s`` the FSA picks ``argmin_k |F_ref - F_k| + W4 E_beta(k_prev -> k)``.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from ..config import PidFsaConfig
from ..levels import chamber_volume
from ..plants import PlantState
from .base import ControlSetup, Reference

__all__ = ["PidFsa", "pid_update", "fsa_select"]


@numba.njit(cache=True)
def pid_update(memory, error, gains, f_min, f_max):
    """Advance the PID one sample; ``memory`` = (integral, derivative, previous error).

    ``gains`` = (Kc, Kp, Ki, Kd, tau_d, h). Returns the force reference, saturated to
    [f_min, f_max].
    """
    kc, kp, ki, kd, tau_d, h = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    memory[1] = (tau_d * memory[1] + kd * (error - memory[2])) / (tau_d + h)
    memory[2] = error
    force = kc * (kp * error + memory[0] + memory[1])
    winding_up = (force > f_max and error > 0.0) or (force < f_min and error < 0.0)
    if not winding_up:
        memory[0] += ki * error * h
    return min(max(force, f_min), f_max)


@numba.njit(cache=True)
def fsa_select(force_ref, previous, x, w4, forces, level_p, areas, dirs, vd, l0, beta):
    """Eq. 21: the 0-based level minimising force error plus ``w4`` times shift loss."""
    n = areas.shape[0]
    best = previous
    best_cost = np.inf
    for k in range(forces.shape[0]):
        loss = 0.0
        for i in range(n):
            dp = level_p[k, i] - level_p[previous, i]
            loss += 0.5 * dp * dp * chamber_volume(vd, l0, areas[i], dirs[i], x) / beta
        cost = abs(force_ref - forces[k]) + w4 * loss
        if cost < best_cost:
            best_cost = cost
            best = k
    return best


class PidFsa:
    """PID+FSA as a :class:`~ddc_core.controllers.base.Controller`.

    Parameters
    ----------
    config : PidFsaConfig
        Gains (Tab. 2), W4, PID sample time and FSA period.
    """

    def __init__(self, config: PidFsaConfig):
        self.config = config
        self.sample_time_s = config.sample_time_s
        self.fsa_every = int(round(config.fsa_period_s / config.sample_time_s))

    def reset(self, setup: ControlSetup) -> None:
        """Clear the PID memory and take the level table of ``setup``."""
        c = self.config
        system, levels = setup.system, setup.levels
        self.system = system
        self.forces = np.ascontiguousarray(levels.forces_n, dtype=float)
        self.level_p = np.ascontiguousarray(levels.pressures_pa, dtype=float)
        self.areas = np.asarray(system.chamber_areas_m2, dtype=float)
        self.dirs = np.asarray(system.chamber_directions, dtype=float)
        self.gains = np.array([c.kc, c.kp, c.ki, c.kd, c.tau_d_s, c.sample_time_s])
        self.memory = np.zeros(3)
        self.steps = 0
        self.level_index = setup.state.level - 1
        self.w4 = c.w4
        self.force_ref_n = 0.0

    def update(self, **fields: Any) -> None:
        """Change W4 live; it applies from the next FSA decision.

        Raises
        ------
        ValueError
            For a field that is not live-tunable, or a value out of its range.
        """
        unknown = sorted(set(fields) - PidFsaConfig.live_fields)
        if unknown:
            raise ValueError(
                f"{', '.join(unknown)}: not live-tunable for pid "
                f"(allowed: {', '.join(sorted(PidFsaConfig.live_fields))})"
            )
        self.config = PidFsaConfig.model_validate({**self.config.model_dump(), **fields})
        self.w4 = self.config.w4

    def step(self, t_s: float, state: PlantState, reference: Reference) -> int:
        """Run one PID sample, and the FSA when its period is due."""
        x_ref, _ = reference.sample(t_s)
        forces = self.forces
        self.force_ref_n = pid_update(
            self.memory, float(x_ref[0]) - state.x_m, self.gains, forces[0], forces[-1]
        )
        if self.steps % self.fsa_every == 0:
            s = self.system
            self.level_index = fsa_select(
                self.force_ref_n,
                self.level_index,
                state.x_m,
                self.w4,
                forces,
                self.level_p,
                self.areas,
                self.dirs,
                s.dead_volume_m3,
                s.half_length_m,
                s.bulk_modulus_pa,
            )
        self.steps += 1
        return self.level_index + 1

    def stats(self) -> dict:
        """PID+FSA keeps no counters beyond the simulation's own."""
        return {}
