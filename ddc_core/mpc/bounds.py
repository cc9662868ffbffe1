"""Admissible cost-to-go bounds of the exact MPC solver (:mod:`ddc_core.mpc.exact`).

A node at depth d of the search has fixed ``k_1..k_d``; it carries the predicted state
``s_d`` and the exact partial cost. These functions bound from below the least cost of
the remaining R = N - d samples over every continuation:

* MPC1 (mode 0): the least tracking cost of the remaining samples over continuous,
  unbounded forces, ``(r - P s_d)' W_R (r - P s_d)``, with
  ``W_R = Q - Q H (H'QH)^+ H'Q`` (:func:`tracking_to_go`, O(1) per node from the
  per-step coefficients of :func:`prepare_tracking`), or where larger the least velocity
  error plus throttling of each remaining sample; the same per sample over the
  positions and velocities reachable with forces in the box [F_min, F_max]
  (:func:`reach_to_go`, O(R)); with W1 > 0, hold the level to the end or hold it j
  samples and then shift (:func:`hold_or_shift`, O(R)), or, counting a second shift,
  :func:`hold_or_two_shifts` (O(K R^2) at worst).
* MPC2 (modes 1 and 2): reachability of the band, at least one more shift when holding
  cannot stay in it, and the throttling at the least reachable speed
  (:func:`band_to_go`); in phase 1, the least largest distance to the band.

Floating-point margins (``BOUND_MARGIN``, ``POSITION_SLACK_M``) are taken off, so a
bound never exceeds the true minimum by rounding.
"""

from __future__ import annotations

import sys

import numba
import numpy as np

from ..numba_cache import drop_stale, kernels_of
from . import clock
from .clock import CHECK_WORK, expired

__all__ = [
    "MODE_TRACKING",
    "MODE_ENERGY",
    "MODE_VIOLATION",
    "BOUND_MARGIN",
    "POSITION_SLACK_M",
    "prepare_tracking",
    "tracking_to_go",
    "hold_or_shift",
    "reach_to_go",
    "band_to_go",
    "hold_or_two_shifts",
]

MODE_TRACKING = 0
MODE_ENERGY = 1
MODE_VIOLATION = 2
# Relative margin taken off the quadratic bound: it dwarfs its rounding error.
BOUND_MARGIN = 1e-9
# Positions within this of a band edge are never used to prune (rounding of predictions).
POSITION_SLACK_M = 1e-9


@numba.njit(cache=True, nogil=True)
def prepare_tracking(xr, vr, track_wp, track_w, ct, wt, deadline, stop):
    """Per depth d: ``b_d = (W P)' r_d``, ``c_d = r_d' W r_d``, their absolute sums, and
    the velocity-and-throttle bound ``sum over samples d+1..N of
    min_v wt (v_ref - v)^2 + ct abs(v)^3``.

    O(N^3) in all, O((N - d)^2) per depth: it stops once
    :func:`~ddc_core.mpc.clock.expired`, looked at before each depth. Returns
    (coefficients, complete); incomplete coefficients must not be used.
    """
    n = xr.shape[0]
    coef = np.zeros((n + 1, 7))  # b0, b1, c, |b0|, |b1|, |c|, velocity-and-throttle
    for d in range(n - 1, -1 if wt > 0.0 else n, -1):
        speed = abs(vr[d])
        # The minimiser in [0, speed] of wt (speed - v)^2 + ct v^3 (root of its slope).
        best = 4.0 * wt * speed / (2.0 * wt + np.sqrt(4.0 * wt * wt + 24.0 * ct * wt * speed))
        least = wt * (speed - best) ** 2 + ct * best**3
        coef[d, 6] = coef[d + 1, 6] + least * (1.0 - BOUND_MARGIN)
    rr = np.empty(2 * n)
    for d in range(n):
        if expired(deadline, stop):
            return coef, False
        r = n - d
        for i in range(r):
            rr[2 * i] = xr[d + i]
            rr[2 * i + 1] = vr[d + i]
        for i in range(2 * r):
            coef[d, 0] += track_wp[r, i, 0] * rr[i]
            coef[d, 1] += track_wp[r, i, 1] * rr[i]
            coef[d, 3] += abs(track_wp[r, i, 0] * rr[i])
            coef[d, 4] += abs(track_wp[r, i, 1] * rr[i])
            for j in range(2 * r):
                t = rr[i] * track_w[r, i, j] * rr[j]
                coef[d, 2] += t
                coef[d, 5] += abs(t)
    return coef, True


@numba.njit(cache=True, nogil=True)
def tracking_to_go(d, n, x, v, pwp, coef, wt):
    """Least tracking cost of samples d+1..N from state (x, v) at depth d, minus margin,
    or, where larger, the sum over those samples of the least velocity error plus
    throttling at any speed (``coef[d, 6]``; the throttling has no other bound there)."""
    r = n - d
    q00, q01, q11 = pwp[r, 0, 0], pwp[r, 0, 1], pwp[r, 1, 1]
    val = (
        q00 * x * x
        + 2.0 * q01 * x * v
        + q11 * v * v
        - 2.0 * (x * coef[d, 0] + v * coef[d, 1])
        + coef[d, 2]
    )
    mag = (
        abs(q00) * x * x
        + 2.0 * abs(q01 * x * v)
        + abs(q11) * v * v
        + 2.0 * (abs(x) * coef[d, 3] + abs(v) * coef[d, 4])
        + coef[d, 5]
    )
    return max(wt * (val - BOUND_MARGIN * mag), coef[d, 6])


@numba.njit(cache=True, nogil=True)
def hold_or_shift(d, n, x, v, f, shift_cost, limit, xr, vr, prm, powers, steps, pwp, coef):
    """MPC1 cost-to-go bound from depth d for W1 > 0.

    Either the level (force f) is held to the end, at its exact cost, or it is held for
    j = 0..R-1 samples (exact cost) and then left, for at least ``shift_cost`` plus the
    quadratic tracking bound from the state reached; the least of these. Stops early
    once the answer is known to be at least ``limit``.
    """
    ct, wt, w2 = prm[1], prm[2], prm[3]
    keep = 1.0 - BOUND_MARGIN
    least = shift_cost + tracking_to_go(d, n, x, v, pwp, coef, wt)
    held = 0.0
    for j in range(1, n - d + 1):
        xj = powers[j, 0, 0] * x + powers[j, 0, 1] * v + steps[j, 0] * f
        vj = powers[j, 1, 0] * x + powers[j, 1, 1] * v + steps[j, 1] * f
        ex = xr[d + j - 1] - xj
        ev = vr[d + j - 1] - vj
        av = abs(vj)
        held += ct * av * av * av + wt * (w2 * ex * ex + ev * ev)
        if held * keep >= least or (held * keep >= limit and least >= limit):
            return least
        if d + j < n:
            least = min(
                least, held * keep + shift_cost + tracking_to_go(d + j, n, xj, vj, pwp, coef, wt)
            )
    return min(least, held * keep)


@numba.njit(cache=True, nogil=True)
def reach_to_go(d, n, x, v, xr, vr, prm, powers, reach):
    """MPC1 cost-to-go bound from depth d with forces in the box [F_min, F_max].

    Each remaining sample separately: the least tracking cost over the interval of
    positions and velocities reachable there, plus the throttling at the least
    reachable speed. It is weaker than the quadratic bound where forces do not
    saturate and far stronger where they do (a reference the drive cannot follow).
    """
    ct, wt, w2 = prm[1], prm[2], prm[3]
    total = 0.0
    for j in range(1, n - d + 1):
        xf = powers[j, 0, 0] * x + powers[j, 0, 1] * v
        vf = powers[j, 1, 0] * x + powers[j, 1, 1] * v
        ex = max(xr[d + j - 1] - (xf + reach[j, 1]), (xf + reach[j, 0]) - xr[d + j - 1], 0.0)
        vlo, vhi = vf + reach[j, 2], vf + reach[j, 3]
        ev = max(vr[d + j - 1] - vhi, vlo - vr[d + j - 1], 0.0)
        slow = vlo if vlo > 0.0 else (-vhi if vhi < 0.0 else 0.0)
        ex = max(ex - POSITION_SLACK_M, 0.0)
        ev = max(ev - POSITION_SLACK_M, 0.0)
        total += wt * (w2 * ex * ex + ev * ev) + ct * slow * slow * slow
    return total * (1.0 - 1e-12)


@numba.njit(cache=True, nogil=True)
def band_to_go(mode, d, n, x, v, f, xr, prm, powers, reach, steps):
    """MPC2 cost-to-go bound from depth d (state x, v, holding force f).

    Mode 1: -1 if some remaining sample cannot reach its band, else the throttling
    bound plus 1 (flag) if holding ``f`` leaves the band. Mode 2: the least largest
    distance of a remaining sample's reachable interval to its band.
    """
    ct, band = prm[1], prm[4]
    throttle = 0.0
    must_shift = False
    worst = 0.0
    for j in range(1, n - d + 1):
        target = xr[d + j - 1]
        xf = powers[j, 0, 0] * x + powers[j, 0, 1] * v
        lo = target - band - (xf + reach[j, 1])
        hi = xf + reach[j, 0] - (target + band)
        if mode == MODE_VIOLATION:
            worst = max(worst, lo, hi)
            continue
        if lo > POSITION_SLACK_M or hi > POSITION_SLACK_M:
            return -1.0, False
        if not must_shift:
            must_shift = abs(target - xf - steps[j, 0] * f) > band + POSITION_SLACK_M
        vf = powers[j, 1, 0] * x + powers[j, 1, 1] * v
        vlo, vhi = vf + reach[j, 2], vf + reach[j, 3]
        slow = vlo if vlo > 0.0 else (-vhi if vhi < 0.0 else 0.0)
        throttle += slow * slow * slow
    if mode == MODE_VIOLATION:
        return worst, False
    return ct * throttle * (1.0 - 1e-12), must_shift


@numba.njit(cache=True, nogil=True)
def hold_or_two_shifts(
    d,
    n,
    x,
    v,
    k,
    forces,
    shift,
    least_out,
    least_any,
    limit,
    xr,
    vr,
    prm,
    powers,
    steps,
    pwp,
    coef,
    deadline,
    stop,
):
    """:func:`hold_or_shift` with the remainder after the first shift bounded tighter.

    Level k is held for j = 0..R-1 samples (exact cost) and then left, or held to the
    end. After it is left, either the new level l is held to the end (its exact cost,
    shift included, least over l) or a second shift follows (at least ``least_out`` out
    of k plus ``least_any``, the cheapest shift of all, plus the quadratic bound from
    the state where k was left). So a remainder that needs two shifts is counted with
    both. O(K R^2) at worst, most candidates stopped early: the search computes it only
    for a child it is about to expand. Returns (bound, stage evaluations done); once
    these pass ``CHECK_WORK`` it looks at :func:`~ddc_core.mpc.clock.expired` before
    each j and, when expired, returns the least of the candidates so far and the cost of
    holding k for j samples (which every later candidate exceeds): still admissible.
    """
    ct, wt, w2, we = prm[1], prm[2], prm[3], prm[0]
    keep = 1.0 - BOUND_MARGIN
    r = n - d
    best = np.inf
    held = 0.0
    evals, look = 0, CHECK_WORK
    for j in range(r):
        if j > 0:  # one more sample holding k
            xj = powers[j, 0, 0] * x + powers[j, 0, 1] * v + steps[j, 0] * forces[k]
            vj = powers[j, 1, 0] * x + powers[j, 1, 1] * v + steps[j, 1] * forces[k]
            ex, ev, av = xr[d + j - 1] - xj, vr[d + j - 1] - vj, abs(vj)
            held += ct * av * av * av + wt * (w2 * ex * ex + ev * ev)
        else:
            xj, vj = x, v
        if held * keep >= best or (held * keep >= limit and best >= limit):
            return best, evals
        if evals >= look:
            look = evals + CHECK_WORK
            if expired(deadline, stop):
                return min(best, held * keep), evals
        cap = min(
            we * (least_out + least_any) * keep + tracking_to_go(d + j, n, xj, vj, pwp, coef, wt),
            best - held * keep,
        )
        for level in range(forces.shape[0]):
            cost = we * shift[k, level] * keep
            if level == k or not cost < cap:
                continue
            for t in range(1, r - j + 1):
                xt = powers[t, 0, 0] * xj + powers[t, 0, 1] * vj + steps[t, 0] * forces[level]
                vt = powers[t, 1, 0] * xj + powers[t, 1, 1] * vj + steps[t, 1] * forces[level]
                ex, ev, av = xr[d + j + t - 1] - xt, vr[d + j + t - 1] - vt, abs(vt)
                cost += (ct * av * av * av + wt * (w2 * ex * ex + ev * ev)) * keep
                evals += 1
                if not cost < cap:
                    break
            cap = min(cap, cost)
        best = min(best, held * keep + cap)
    # held to the end
    xj = powers[r, 0, 0] * x + powers[r, 0, 1] * v + steps[r, 0] * forces[k]
    vj = powers[r, 1, 0] * x + powers[r, 1, 1] * v + steps[r, 1] * forces[k]
    ex, ev, av = xr[n - 1] - xj, vr[n - 1] - vj, abs(vj)
    held += ct * av * av * av + wt * (w2 * ex * ex + ev * ev)
    return min(best, held * keep), evals + r


# numba checks a cached kernel against this file only; these kernels compile in
# kernels of the modules below.
drop_stale(kernels_of(sys.modules[__name__]), [clock])
