"""The plants' numba kernels: one integration step and ``advance_*`` loops per plant.

:class:`ddc_core.plants.Plant` holds the state arrays these kernels update in place;
the fused PID+FSA loop (``ddc_core.engine_pid``) calls them too.

Integration
-----------
* ``ideal``: the exact zero-order-hold solution of M a + B v + K x = F over each step,
  shift losses 0.5 dp^2 V / beta charged at each level change and throttling
  kt abs(v)^3 integrated by the trapezoid rule.
* ``lag``: the ideal plant with each chamber pressure, and so the force, following its
  level through the first-order lag of eq. 20 (exact exponential per step; the load sees
  the step's mean force). Eq. 20 has no flow model, so the lag plant books each chamber
  as a chamber whose pressure follows the lag: the compression flow ``V / beta dp`` comes
  from the line at line pressure and loses the drop to the chamber's mean pressure over
  the step (shift loss, never negative: the pressure moves toward the line's); the
  motion flow is exchanged at the chamber's own pressure, so the lag itself books no
  motion loss (a real chamber's pressure answers to the motion, which eq. 20 ignores).
  The ledger then closes as the ideal plant's does.
* ``hydraulic``: eq. 1-4 with the implicit trapezoidal rule (A-stable, second order,
  no numerical dissipation of stored fluid energy), solved per step by Newton on the
  arrow-shaped Jacobian: each chamber pressure couples only to the velocity, so the
  linear solve is a scalar Schur complement. The orifice law is
  ``Q = kv dp / (dp^2 + p_t^2)^(1/4)``: ``kv sqrt(abs(dp))`` above the laminar transition
  ``p_t`` and linear with finite gain ``kv / sqrt(p_t)`` below it, smooth everywhere.
  Chamber volumes are evaluated at the predicted mid-step position.
"""

from __future__ import annotations

import sys

import numba
import numpy as np

from . import levels
from .levels import chamber_volume
from .numba_cache import drop_stale, kernels_of

__all__ = [
    "advance_ideal",
    "advance_lag",
    "advance_hydraulic",
    "orifice_flow",
    "LEDGER_SHIFT_LOSS",
    "LEDGER_MOTION_LOSS",
    "LEDGER_PISTON_WORK",
    "LEDGER_DAMPER_LOSS",
    "LEDGER_LINES",
    "ledger_size",
    "SHIFT_SETTLE_PA",
]

LEDGER_SHIFT_LOSS = 0
LEDGER_MOTION_LOSS = 1
LEDGER_PISTON_WORK = 2
LEDGER_DAMPER_LOSS = 3
LEDGER_LINES = 4  # then per line: drawn, returned (netted), drawn, returned (per valve)

# Scalar parameters, packed into one float64 array for the kernels.
_M, _B, _K, _BETA, _VD, _L0, _KV, _PT, _TSW, _H, _LIMIT, _KT, _SETTLE = range(13)
_TAUF = 13  # eq. 20's tau_f; 0 except on the lag plant
SHIFT_SETTLE_PA = 1e5


def ledger_size(n_lines: int) -> int:
    """Length of a plant's ledger: the four energies, then four entries per line.

    Per line, drawn and returned netted over the line's open valves at each step (oil
    passing between two chambers through a shared line is neither), then drawn and
    returned summed per valve (each valve's flow on its own).
    """
    return LEDGER_LINES + 4 * n_lines


@numba.njit(cache=True, inline="always")
def _book(ledger, first, j, m, e):
    """Book ``e`` (J) from line ``j``: drawn at ``first + j`` if positive, else returned
    at ``first + m + j``."""
    if e > 0.0:
        ledger[first + j] += e
    else:
        ledger[first + m + j] -= e


@numba.njit(cache=True)
def orifice_flow(dp, kv, p_t):
    """Flow through an open orifice for pressure drop ``dp`` (upstream minus chamber)."""
    return kv * dp / np.sqrt(np.sqrt(dp * dp + p_t * p_t))


@numba.njit(cache=True, inline="always")
def _orifice_gain(dp, kv, p_t):
    s = dp * dp + p_t * p_t
    return kv * (0.5 * dp * dp + p_t * p_t) / (s * np.sqrt(np.sqrt(s)))


@numba.njit(cache=True, inline="always")
def _chamber_flows(p, u, line_p, sc, q, g):
    """Net inflow ``q[i]`` of each chamber and its gain ``g[i] = -dq/dp``."""
    n, m = u.shape
    for i in range(n):
        qi = 0.0
        gi = 0.0
        for j in range(m):
            if u[i, j] > 0.0:
                dp = line_p[j] - p[i]
                qi += u[i, j] * orifice_flow(dp, sc[_KV], sc[_PT])
                gi += u[i, j] * _orifice_gain(dp, sc[_KV], sc[_PT])
        q[i] = qi
        g[i] = gi


@numba.njit(cache=True, inline="always")
def _valve_power(p, u, line_p, sc, ledger, valve, h):
    """Add ``h`` times the line and valve powers at pressures ``p`` (for the trapezoid)."""
    n, m = u.shape
    for j in range(m):
        net = 0.0
        for i in range(n):
            if u[i, j] > 0.0:
                qij = u[i, j] * orifice_flow(line_p[j] - p[i], sc[_KV], sc[_PT])
                e = line_p[j] * qij * h
                net += e
                _book(ledger, LEDGER_LINES + 2 * m, j, m, e)
                valve[i] += (line_p[j] - p[i]) * qij * h
        _book(ledger, LEDGER_LINES, j, m, net)


@numba.njit(cache=True)
def _hydraulic_step(
    s, u, shifting, ledger, level, target, sc, ad, bd, areas, dirs, line_p, level_p, w
):
    """One implicit-trapezoid step of eq. 1-4; updates ``s = (x, v, p...)`` in place.

    ``w`` is a (9, n_chambers) work array, so that the step allocates nothing.
    """
    n, m = u.shape
    h = sc[_H]
    mass, damp, stiff, beta = sc[_M], sc[_B], sc[_K], sc[_BETA]
    p0, q0, g0, p1, q1, g1, vol, r, jii = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8]
    x0 = s[0]
    v0 = s[1]
    # Valve openings move toward their targets (instantly when no ramp is set).
    for i in range(n):
        for j in range(m):
            goal = 1.0 if target[i] == j else 0.0
            if sc[_TSW] <= 0.0:
                u[i, j] = goal
            elif u[i, j] < goal:
                u[i, j] = min(goal, u[i, j] + h / sc[_TSW])
            elif u[i, j] > goal:
                u[i, j] = max(goal, u[i, j] - h / sc[_TSW])
    force0 = 0.0
    for i in range(n):
        p0[i] = s[2 + i]
        force0 += dirs[i] * areas[i] * p0[i]
        vol[i] = chamber_volume(sc[_VD], sc[_L0], areas[i], dirs[i], x0 + 0.5 * h * v0)
    _chamber_flows(p0, u, line_p, sc, q0, g0)
    # Newton on (p1, v1) with x1 = x0 + h (v0 + v1) / 2, from a linearised Euler guess.
    accel0 = force0 - damp * v0 - stiff * x0
    v1 = v0 + h * accel0 / mass
    for i in range(n):
        c = h * beta / vol[i]
        p1[i] = p0[i] + c * (q0[i] - dirs[i] * areas[i] * v0) / (1.0 + c * g0[i])
    jvv = 1.0 + 0.5 * h * damp / mass + 0.25 * h * h * stiff / mass
    for _ in range(50):
        _chamber_flows(p1, u, line_p, sc, q1, g1)
        x1 = x0 + 0.5 * h * (v0 + v1)
        force1 = 0.0
        for i in range(n):
            force1 += dirs[i] * areas[i] * p1[i]
        r_v = v1 - v0 - 0.5 * h / mass * (accel0 + force1 - damp * v1 - stiff * x1)
        schur = jvv
        rhs = -r_v
        for i in range(n):
            c = 0.5 * h * beta / vol[i]
            a = dirs[i] * areas[i]
            r[i] = p1[i] - p0[i] - c * (q0[i] + q1[i] - a * (v0 + v1))
            jii[i] = 1.0 + c * g1[i]
            j_vi = -0.5 * h / mass * a
            schur -= j_vi * c * a / jii[i]
            rhs += j_vi * r[i] / jii[i]
        dv = rhs / schur
        v1 += dv
        biggest = 0.0
        for i in range(n):
            dpi = -(r[i] + 0.5 * h * beta / vol[i] * dirs[i] * areas[i] * dv) / jii[i]
            p1[i] += dpi
            biggest = max(biggest, abs(dpi))
        if biggest < 1e-3:
            break
    x1 = x0 + 0.5 * h * (v0 + v1)
    force1 = 0.0
    for i in range(n):
        force1 += dirs[i] * areas[i] * p1[i]
    # Trapezoid quadrature of every power in the ledger; r collects each valve's loss.
    r[:] = 0.0
    _valve_power(p0, u, line_p, sc, ledger, r, 0.5 * h)
    _valve_power(p1, u, line_p, sc, ledger, r, 0.5 * h)
    for i in range(n):
        if shifting[i]:
            ledger[LEDGER_SHIFT_LOSS] += r[i]
            if abs(line_p[target[i]] - p1[i]) < sc[_SETTLE]:
                shifting[i] = False
        else:
            ledger[LEDGER_MOTION_LOSS] += r[i]
    ledger[LEDGER_PISTON_WORK] += 0.5 * h * (force0 * v0 + force1 * v1)
    ledger[LEDGER_DAMPER_LOSS] += 0.5 * h * damp * (v0 * v0 + v1 * v1)
    s[0] = x1
    s[1] = v1
    for i in range(n):
        s[2 + i] = p1[i]


@numba.njit(cache=True, inline="always")
def _throttle(area, sc, v0, v1):
    """Throttling energy kt abs(v)^3 of one chamber's motion flow over a step (trapezoid)."""
    return area**3 / sc[_KV] ** 2 * 0.5 * (abs(v0) ** 3 + abs(v1) ** 3) * sc[_H]


@numba.njit(cache=True, inline="always")
def _ideal_step(
    s, u, shifting, ledger, level, target, sc, ad, bd, areas, dirs, line_p, level_p, force
):
    """One exact ZOH step of the load under constant ``force``, with modelled losses."""
    n = areas.shape[0]
    m = line_p.shape[0]
    h = sc[_H]
    x0 = s[0]
    v0 = s[1]
    x1 = ad[0, 0] * x0 + ad[0, 1] * v0 + bd[0] * force
    v1 = ad[1, 0] * x0 + ad[1, 1] * v0 + bd[1] * force
    dx = x1 - x0
    net = np.zeros(m)
    for i in range(n):
        j = target[i]
        throttle = _throttle(areas[i], sc, v0, v1)
        e = dirs[i] * areas[i] * line_p[j] * dx + throttle
        net[j] += e
        _book(ledger, LEDGER_LINES + 2 * m, j, m, e)
        ledger[LEDGER_MOTION_LOSS] += throttle
    for j in range(m):
        _book(ledger, LEDGER_LINES, j, m, net[j])
    ledger[LEDGER_PISTON_WORK] += force * dx
    ledger[LEDGER_DAMPER_LOSS] += 0.5 * h * sc[_B] * (v0 * v0 + v1 * v1)
    s[0] = x1
    s[1] = v1


@numba.njit(cache=True, inline="always")
def _ideal_shift(s, new_level, ledger, sc, areas, dirs, line_p, level_p, level_lines):
    """Charge the compression loss of shifting every chamber to ``new_level`` at once."""
    n = areas.shape[0]
    m = line_p.shape[0]
    net = np.zeros(m)
    for i in range(n):
        pa = s[2 + i]
        pb = level_p[new_level, i]
        if pa == pb:
            continue
        vol = chamber_volume(sc[_VD], sc[_L0], areas[i], dirs[i], s[0])
        e = pb * vol * (pb - pa) / sc[_BETA]
        j = level_lines[new_level, i]
        net[j] += e
        _book(ledger, LEDGER_LINES + 2 * m, j, m, e)
        ledger[LEDGER_SHIFT_LOSS] += 0.5 * (pb - pa) ** 2 * vol / sc[_BETA]
        s[2 + i] = pb
    for j in range(m):
        _book(ledger, LEDGER_LINES, j, m, net[j])


@numba.njit(cache=True, inline="always")
def _record(s, ledger, level, rec, rec_levels, rec_pos, areas, dirs, n_lines):
    """Write one row (x, v, F, p..., cumulative net line energies) of the record."""
    n = areas.shape[0]
    f = 0.0
    for i in range(n):
        f += dirs[i] * areas[i] * s[2 + i]
    rec[rec_pos, 0] = s[0]
    rec[rec_pos, 1] = s[1]
    rec[rec_pos, 2] = f
    for i in range(n):
        rec[rec_pos, 3 + i] = s[2 + i]
    for j in range(n_lines):
        rec[rec_pos, 3 + n + j] = ledger[LEDGER_LINES + j] - ledger[LEDGER_LINES + n_lines + j]
    rec_levels[rec_pos] = level + 1


@numba.njit(cache=True, inline="always")
def _advance_steps(
    step, scratch, s, u, shifting, current, ledger, level, target, n_steps, stride, rec,
    rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
):  # fmt: skip
    """The one ``advance_*`` loop: ``n_steps`` calls of the plant's ``step``, each counted,
    a row recorded every ``stride`` steps; see :func:`advance_hydraulic` for the result.

    ``step(s, u, shifting, ledger, level, target, sc, ad, bd, areas, dirs, line_p, level_p,
    scratch)`` advances the state by one step (``scratch``: what the plant's step keeps
    across steps). numba inlines this loop into each ``advance_*`` kernel, so ``step`` is
    fixed at compile time and each kernel compiles its own plant's step only.
    """
    n_lines = line_p.shape[0]
    for _ in range(n_steps):
        step(
            s, u, shifting, ledger, level, target, sc, ad, bd, areas, dirs, line_p, level_p, scratch
        )
        current[2] += 1
        if current[2] % stride == 0 and rec_pos < rec.shape[0]:
            _record(s, ledger, level, rec, rec_levels, rec_pos, areas, dirs, n_lines)
            rec_pos += 1
        if abs(s[0]) > sc[_LIMIT]:
            return -1 - rec_pos
    return rec_pos


@numba.njit(cache=True, inline="always")
def _count_shift(current, level, level_lines):
    """Book a level change: one shift, and two valve actions per chamber changing line."""
    for i in range(level_lines.shape[1]):
        if level_lines[current[0], i] != level_lines[level, i]:
            current[3] += 2
    current[0] = level
    current[1] += 1


@numba.njit(cache=True, inline="always")
def _lag_step(s, u, shifting, ledger, level, target, sc, ad, bd, areas, dirs, line_p, level_p, lag):
    """One lag-plant step (eq. 20); ``lag`` holds the decay and mean share over a step and the
    work arrays of the mean pressures, pressure changes and ideal step's booking."""
    decay, mean_share, p_mean, dp, motion = lag
    force = 0.0
    for i in range(areas.shape[0]):
        gap = s[2 + i] - level_p[level, i]
        p_mean[i] = level_p[level, i] + gap * mean_share
        force += dirs[i] * areas[i] * p_mean[i]
        dp[i] = gap * (decay - 1.0)
        s[2 + i] = level_p[level, i] + gap * decay
    x0, v0 = s[0], s[1]
    motion[:LEDGER_LINES] = 0.0
    _ideal_step(
        s, u, shifting, motion, level, target, sc, ad, bd, areas, dirs, line_p, level_p, force
    )
    ledger[:LEDGER_LINES] += motion[:LEDGER_LINES]
    _lag_lines(s, x0, v0, p_mean, dp, ledger, sc, areas, dirs, line_p, target, line_p.shape[0])


@numba.njit(cache=True)
def advance_ideal(
    s,
    u,
    shifting,
    current,
    ledger,
    level,
    n_steps,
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
):
    """Apply 0-based ``level`` to the ideal plant; see :func:`advance_hydraulic`."""
    if sc[_TAUF] > 0.0:  # the lag plant (and so the fused PID loop) runs through here
        return advance_lag(
            s,
            u,
            shifting,
            current,
            ledger,
            level,
            n_steps,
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
    n = areas.shape[0]
    if level != current[0]:
        _ideal_shift(s, level, ledger, sc, areas, dirs, line_p, level_p, level_lines)
        _count_shift(current, level, level_lines)
    target = level_lines[level]
    force = 0.0
    for i in range(n):
        force += dirs[i] * areas[i] * level_p[level, i]
    return _advance_steps(
        _ideal_step, force,
        s, u, shifting, current, ledger, level, target, n_steps, stride, rec, rec_levels,
        rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
    )  # fmt: skip


@numba.njit(cache=True, inline="always")
def _lag_lines(s, x0, v0, p_mean, dp, ledger, sc, areas, dirs, line_p, lines, m):
    """Book one lag step's line energies (netted per line and per valve) and shift loss:
    compression flow ``V / beta dp`` at line pressure, motion flow at ``p_mean``."""
    n = areas.shape[0]
    for j in range(m):
        net = 0.0
        for i in range(n):
            if lines[i] != j:
                continue
            vol = chamber_volume(sc[_VD], sc[_L0], areas[i], dirs[i], 0.5 * (x0 + s[0]))
            compression = vol / sc[_BETA] * dp[i]
            p_mid = s[2 + i] - 0.5 * dp[i]
            ledger[LEDGER_SHIFT_LOSS] += (line_p[j] - p_mid) * compression
            e = line_p[j] * compression + dirs[i] * areas[i] * p_mean[i] * (s[0] - x0)
            e += _throttle(areas[i], sc, v0, s[1])
            net += e
            _book(ledger, LEDGER_LINES + 2 * m, j, m, e)
        _book(ledger, LEDGER_LINES, j, m, net)


@numba.njit(cache=True)
def advance_lag(
    s,
    u,
    shifting,
    current,
    ledger,
    level,
    n_steps,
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
):
    """Apply 0-based ``level`` to the lag plant (eq. 20); see :func:`advance_hydraulic`.

    The pressures approach the level's by ``exp(-t / tau_f)``; each step books the
    compression and motion flows as the module docstring says.
    """
    n = areas.shape[0]
    if level != current[0]:
        _count_shift(current, level, level_lines)
    target = level_lines[level]
    h = sc[_H]
    decay = np.exp(-h / sc[_TAUF])
    mean_share = sc[_TAUF] / h * (1.0 - decay)  # of the initial gap, averaged over a step
    p_mean = np.empty(n)
    dp = np.empty(n)
    motion = np.zeros(ledger.shape[0])  # the ideal step's booking, of which the lag keeps part
    return _advance_steps(
        _lag_step, (decay, mean_share, p_mean, dp, motion),
        s, u, shifting, current, ledger, level, target, n_steps, stride, rec, rec_levels,
        rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
    )  # fmt: skip


@numba.njit(cache=True)
def advance_hydraulic(
    s,
    u,
    shifting,
    current,
    ledger,
    level,
    n_steps,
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
):
    """Apply 0-based ``level`` for ``n_steps`` steps, recording every ``stride`` steps.

    ``current`` holds (level, shifts, steps, valve actions) and is updated in place, as are
    the state ``s``, valve openings ``u``, per-chamber ``shifting`` flags and ``ledger``.

    Returns
    -------
    int
        The next free row of ``rec``; negative (minus one minus it) when the stroke limit
        was left, in which case the kernel stops at that step.
    """
    n = areas.shape[0]
    if level != current[0]:
        for i in range(n):
            if level_lines[current[0], i] != level_lines[level, i]:
                shifting[i] = True
        _count_shift(current, level, level_lines)
    target = level_lines[level]
    return _advance_steps(
        _hydraulic_step, np.empty((9, n)),
        s, u, shifting, current, ledger, level, target, n_steps, stride, rec, rec_levels,
        rec_pos, sc, ad, bd, areas, dirs, line_p, level_p,
    )  # fmt: skip


# They inline levels.chamber_volume.
drop_stale(kernels_of(sys.modules[__name__]), [levels])
