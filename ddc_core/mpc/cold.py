"""Seeded random "cold" MPC problems: steps with no useful warm start.

A cold step is what the controller meets after a disturbance, a reference jump, a
trajectory switch or a setting changed live: the state, the applied level and the
reference window bear no relation to the previous plan. :func:`cold_problems` draws them
in closed-loop-like conditions (``numpy.random.default_rng(seed)``, one draw per problem
in this order):

* position ``x ~ U(-0.15, 0.15)`` m (inside the 0.25 m stroke), velocity
  ``v ~ U(-0.03, 0.03)`` m/s, previous level uniform over ``1..K``;
* a reference offset ``o ~ U(-5, 5)`` mm from x;
* with probability 1/2 the reference holds at ``x + o``; otherwise it makes a quintic
  move (eq. 22-23 of the paper's trajectory) of amplitude ``A ~ U(-50, 50)`` mm and
  duration ``D ~ U(1, 4)`` s that started ``t_0 ~ U(-D, T_H)`` s from now, from
  ``x + o`` (the default trajectory moves 6-18 cm in 2-5 s; its peak acceleration,
  at most 0.29 m/s^2 here, is within what the drive's force range gives the load);
* the preview samples it at ``n T_s``, n = 1..N (positions and velocities).

The solver starts from "hold the previous level" (no warm start).
"""

from __future__ import annotations

import numpy as np

from .model import MpcModel
from .problem import MpcProblem

__all__ = ["cold_problems", "quintic_reference"]


def quintic_reference(
    times_s: np.ndarray, start_m: float, amplitude_m: float, t0_s: float, duration_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity of a rest-to-rest quintic move at ``times_s``."""
    tau = np.clip((times_s - t0_s) / duration_s, 0.0, 1.0)
    x = start_m + amplitude_m * tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    v = amplitude_m / duration_s * 30.0 * tau**2 * (1.0 - tau) ** 2
    return x, v


def cold_problems(model: MpcModel, count: int, seed: int = 0) -> list[MpcProblem]:
    """``count`` random cold problems for ``model`` (distribution in the module doc)."""
    rng = np.random.default_rng(seed)
    n, ts = model.horizon_steps, model.sample_time_s
    times = ts * np.arange(1, n + 1)
    problems = []
    for _ in range(count):
        x = rng.uniform(-0.15, 0.15)
        v = rng.uniform(-0.03, 0.03)
        previous = int(rng.integers(1, model.level_count + 1))
        start = x + rng.uniform(-5e-3, 5e-3)
        moving = rng.random() < 0.5
        amplitude = rng.uniform(-0.05, 0.05)
        duration = rng.uniform(1.0, 4.0)
        t0 = rng.uniform(-duration, n * ts)
        if moving:
            x_ref, v_ref = quintic_reference(times, start, amplitude, t0, duration)
        else:
            x_ref, v_ref = np.full(n, start), np.zeros(n)
        problems.append(MpcProblem(model, x, v, previous, x_ref, v_ref))
    return problems
