"""Exact solver of the MPC integer problem: depth-first branch and bound in numba.

The tree has one level per horizon step; a node at depth d fixes ``k_1..k_d`` and
carries the predicted state ``s_d`` and the exact partial cost ``g_d`` (the sum of the
stage costs of samples 1..d, computed by :func:`_stage` like the leaves). Every stage
cost is non-negative, so ``g_d`` already bounds the subtree; the bound adds an
admissible cost-to-go:

* MPC1 (mode 0): the least tracking cost of the remaining R = N - d samples over
  continuous, unbounded forces, ``(r - P s_d)' W_R (r - P s_d)``, with
  ``W_R = Q - Q H (H'QH)^+ H'Q``. It is a quadratic in ``s_d`` whose coefficients are
  precomputed per step (:func:`_prepare_tracking`), so the bound costs O(1) per node.
  With W1 > 0 the remainder either holds the level to the end (its exact cost) or holds
  it for j samples (exact cost) and then shifts (at least the cheapest shift from this
  level plus the quadratic bound from the state reached); the bound is the least over
  these R + 1 cases, O(R).
* MPC2 (mode 1): reachability (with forces free in [F_min, F_max], the position at each
  remaining sample must be able to meet ``[x_ref - delta, x_ref + delta]``, else the
  node is infeasible), at least one more shift when holding the level cannot stay in
  the band, and the throttling loss at the least speed reachable at each sample.
* MPC2 phase 1 (mode 2), used only when no sequence meets the band: the largest
  violation so far, maxed with the distance of each remaining sample's reachable
  interval to its band.

Children are all K levels, bounded, filtered against the incumbent and visited
best-bound first; the incumbent starts from the warm start (the shifted previous
solution). A node is pruned when its bound is not below the incumbent; since bounds
never exceed the true subtree minimum (floating-point margins are subtracted, see
``_BOUND_MARGIN``), the search proves optimality when it finishes. Under a node budget
it stops early and reports the least bound of the unexplored nodes; so it does at a
wall-clock deadline or when a caller sets the shared stop flag (checked every
``CHECK_PERIOD_NODES`` nodes; the kernels release the GIL, so another thread can set it).
"""

from __future__ import annotations

import numba
import numpy as np

from .clock import monotonic_s

__all__ = ["MODE_TRACKING", "MODE_ENERGY", "MODE_VIOLATION", "solve_kernel",
           "VIOLATION_TIE_M", "STOP_REASONS", "CHECK_PERIOD_NODES"]

MODE_TRACKING = 0
MODE_ENERGY = 1
MODE_VIOLATION = 2
# Sequences whose largest violation is within this of the least are tied (MPC2 phase 2).
VIOLATION_TIE_M = 1e-9
# Why a search ended, by the kernel's code: proven, node budget, deadline, stop flag.
STOP_REASONS = (None, "node_budget", "time_budget", "cancelled")
_DONE, _NODES, _TIME, _CANCELLED = 0, 1, 2, 3
# The deadline and the stop flag are checked every this many nodes (a power of two).
CHECK_PERIOD_NODES = 32
# Relative margin taken off the quadratic bound: it dwarfs its rounding error.
_BOUND_MARGIN = 1e-9
# Positions within this of a band edge are never used to prune (rounding of predictions).
_POSITION_SLACK_M = 1e-9


@numba.njit(cache=True, nogil=True)
def _stage(mode, x, v, f, kp, k, x_ref, v_ref, shift, prm, g, a, b):
    """Predicted state after one step with force ``f`` and the new partial cost."""
    x1 = a[0, 0] * x + a[0, 1] * v + b[0] * f
    v1 = a[1, 0] * x + a[1, 1] * v + b[1] * f
    ex = x_ref - x1
    we, ct, wt, w2, band = prm[0], prm[1], prm[2], prm[3], prm[4]
    if mode == MODE_VIOLATION:
        return x1, v1, max(g, abs(ex) - band, 0.0)
    av = abs(v1)
    cost = g + (we * shift[kp, k] + ct * av * av * av)
    if mode == MODE_TRACKING:
        ev = v_ref - v1
        cost += wt * (w2 * ex * ex + ev * ev)
    elif abs(ex) > band:
        cost = np.inf
    return x1, v1, cost


@numba.njit(cache=True, nogil=True)
def _prepare_tracking(xr, vr, track_wp, track_w):
    """Per depth d: ``b_d = (W P)' r_d``, ``c_d = r_d' W r_d`` and their absolute sums."""
    n = xr.shape[0]
    coef = np.zeros((n + 1, 6))  # b0, b1, c, |b0|, |b1|, |c|
    rr = np.empty(2 * n)
    for d in range(n):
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
    return coef


@numba.njit(cache=True, nogil=True)
def _tracking_to_go(d, n, x, v, pwp, coef, wt):
    """Least tracking cost of samples d+1..N from state (x, v) at depth d, minus margin."""
    r = n - d
    q00, q01, q11 = pwp[r, 0, 0], pwp[r, 0, 1], pwp[r, 1, 1]
    val = (q00 * x * x + 2.0 * q01 * x * v + q11 * v * v
           - 2.0 * (x * coef[d, 0] + v * coef[d, 1]) + coef[d, 2])
    mag = (abs(q00) * x * x + 2.0 * abs(q01 * x * v) + abs(q11) * v * v
           + 2.0 * (abs(x) * coef[d, 3] + abs(v) * coef[d, 4]) + coef[d, 5])
    return max(wt * (val - _BOUND_MARGIN * mag), 0.0)


@numba.njit(cache=True, nogil=True)
def _hold_or_shift(d, n, x, v, f, shift_cost, limit, xr, vr, prm, powers, steps, pwp,
                   coef):
    """MPC1 cost-to-go bound from depth d for W1 > 0.

    Either the level (force f) is held to the end, at its exact cost, or it is held for
    j = 0..R-1 samples (exact cost) and then left, for at least ``shift_cost`` plus the
    quadratic tracking bound from the state reached; the least of these. Stops early
    once the answer is known to be at least ``limit``.
    """
    ct, wt, w2 = prm[1], prm[2], prm[3]
    keep = 1.0 - _BOUND_MARGIN
    least = shift_cost + _tracking_to_go(d, n, x, v, pwp, coef, wt)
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
            least = min(least, held * keep + shift_cost
                        + _tracking_to_go(d + j, n, xj, vj, pwp, coef, wt))
    return min(least, held * keep)


@numba.njit(cache=True, nogil=True)
def _reach_to_go(d, n, x, v, xr, vr, prm, powers, reach):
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
        ex = max(xr[d + j - 1] - (xf + reach[j, 1]), (xf + reach[j, 0]) - xr[d + j - 1],
                 0.0)
        vlo, vhi = vf + reach[j, 2], vf + reach[j, 3]
        ev = max(vr[d + j - 1] - vhi, vlo - vr[d + j - 1], 0.0)
        slow = vlo if vlo > 0.0 else (-vhi if vhi < 0.0 else 0.0)
        ex = max(ex - _POSITION_SLACK_M, 0.0)
        ev = max(ev - _POSITION_SLACK_M, 0.0)
        total += wt * (w2 * ex * ex + ev * ev) + ct * slow * slow * slow
    return total * (1.0 - 1e-12)


@numba.njit(cache=True, nogil=True)
def _band_to_go(mode, d, n, x, v, f, xr, prm, powers, reach, steps):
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
        if lo > _POSITION_SLACK_M or hi > _POSITION_SLACK_M:
            return -1.0, False
        if not must_shift:
            must_shift = abs(target - xf - steps[j, 0] * f) > band + _POSITION_SLACK_M
        vf = powers[j, 1, 0] * x + powers[j, 1, 1] * v
        vlo, vhi = vf + reach[j, 2], vf + reach[j, 3]
        slow = vlo if vlo > 0.0 else (-vhi if vhi < 0.0 else 0.0)
        throttle += slow * slow * slow
    if mode == MODE_VIOLATION:
        return worst, False
    return ct * throttle * (1.0 - 1e-12), must_shift


@numba.njit(cache=True, nogil=True)
def _expand(mode, d, n, x, v, kp, g, inc, xr, vr, forces, shift, min_shift, prm, a, b,
            powers, reach, steps, pwp, coef, use_bound, cand, bnd, cx, cv, cg):
    """Bound every child of the node at depth d; keep those below ``inc``, sorted."""
    count = 0
    last = d + 1 == n
    for k in range(forces.shape[0]):
        f = forces[k]
        x1, v1, cost = _stage(mode, x, v, f, kp, k, xr[d], vr[d], shift, prm, g, a, b)
        if not cost < inc:
            continue
        bound = cost
        if use_bound and not last:
            if mode == MODE_TRACKING:
                to_go = _tracking_to_go(d + 1, n, x1, v1, pwp, coef, prm[2])
                if cost + to_go < inc:
                    to_go = max(to_go, _reach_to_go(d + 1, n, x1, v1, xr, vr, prm, powers,
                                                    reach))
                if prm[0] > 0.0 and cost + to_go < inc:
                    to_go = max(to_go, _hold_or_shift(d + 1, n, x1, v1, f,
                                                      prm[0] * min_shift[k], inc - cost, xr,
                                                      vr, prm, powers, steps, pwp, coef))
                bound += to_go
            else:
                extra, must_shift = _band_to_go(mode, d + 1, n, x1, v1, f, xr, prm, powers,
                                                reach, steps)
                if mode == MODE_VIOLATION:
                    bound = max(bound, extra)
                elif extra < 0.0:
                    continue
                else:
                    bound += extra + (prm[0] * min_shift[k] if must_shift else 0.0)
        if bound < inc:
            cand[d, count] = k
            bnd[d, count] = bound
            cx[d, k] = x1
            cv[d, k] = v1
            cg[d, k] = cost
            count += 1
    # Shell sort by bound (gaps 1, 4, 13, ...: insertion sort for the usual few survivors).
    gap = 1
    while gap < count // 3:
        gap = 3 * gap + 1
    while gap > 0:
        for i in range(gap, count):
            kb, bb = cand[d, i], bnd[d, i]
            j = i - gap
            while j >= 0 and bnd[d, j] > bb:
                cand[d, j + gap] = cand[d, j]
                bnd[d, j + gap] = bnd[d, j]
                j -= gap
            cand[d, j + gap] = kb
            bnd[d, j + gap] = bb
        gap //= 3
    return count


@numba.njit(cache=True, nogil=True)
def _path_value(mode, s0, prev, seq, xr, vr, forces, shift, prm, a, b):
    """Cost of one sequence (0-based levels) by the same stage arithmetic as the search."""
    x, v, g, kp = s0[0], s0[1], 0.0, prev
    for d in range(seq.shape[0]):
        k = seq[d]
        x, v, g = _stage(mode, x, v, forces[k], kp, k, xr[d], vr[d], shift, prm, g, a, b)
        kp = k
    return g


@numba.njit(cache=True, nogil=True)
def _branch_and_bound(mode, s0, prev, xr, vr, forces, shift, prm, a, b, powers, reach,
                      steps, pwp, coef, warm, budget, deadline, stop, use_bound):
    """Depth-first branch and bound; returns (best, value, nodes, lower bound, reason).

    ``reason`` is ``_DONE`` (proven) or why it stopped early: ``budget`` nodes visited,
    ``monotonic_s() >= deadline``, or ``stop[0] != 0``.
    """
    n, levels = xr.shape[0], forces.shape[0]
    min_shift = np.empty(levels)
    for k in range(levels):
        least = np.inf
        for j in range(levels):
            if j != k and shift[k, j] < least:
                least = shift[k, j]
        min_shift[k] = least if least < np.inf else 0.0
    cand = np.empty((n, levels), dtype=np.int64)
    bnd = np.empty((n, levels))
    cx = np.empty((n, levels))
    cv = np.empty((n, levels))
    cg = np.empty((n, levels))
    ncand = np.zeros(n, dtype=np.int64)
    pos = np.zeros(n, dtype=np.int64)
    seq = np.empty(n, dtype=np.int64)
    # The node being expanded: its state, level and partial cost.
    node_x, node_v, node_level, node_cost = s0[0], s0[1], prev, 0.0
    best = warm.copy()
    inc = _path_value(mode, s0, prev, warm, xr, vr, forces, shift, prm, a, b)
    d = 0
    expand = True
    nodes = 0
    reason = _DONE
    while d >= 0:
        if expand:  # the only call site, which keeps compile time down
            ncand[d] = _expand(mode, d, n, node_x, node_v, node_level, node_cost, inc, xr, vr,
                               forces, shift, min_shift, prm, a, b, powers, reach, steps, pwp,
                               coef, use_bound, cand, bnd, cx, cv, cg)
            pos[d] = 0
            expand = False
        if pos[d] >= ncand[d] or not bnd[d, pos[d]] < inc:
            d -= 1
            if d >= 0:
                pos[d] += 1
            continue
        if nodes >= budget:
            reason = _NODES
            break
        if nodes & (CHECK_PERIOD_NODES - 1) == 0:
            if stop[0] != 0:
                reason = _CANCELLED
                break
            if monotonic_s() >= deadline:
                reason = _TIME
                break
        nodes += 1
        k = cand[d, pos[d]]
        seq[d] = k
        if d == n - 1:
            if cg[d, k] < inc:
                inc = cg[d, k]
                best[:] = seq
            pos[d] += 1
            continue
        node_x, node_v, node_level, node_cost = cx[d, k], cv[d, k], k, cg[d, k]
        d += 1
        expand = True
    lower = inc
    if reason != _DONE:
        for level in range(d + 1):
            if pos[level] < ncand[level]:
                lower = min(lower, bnd[level, pos[level]])
    return best, inc, nodes, lower, reason


@numba.njit(cache=True, nogil=True)
def solve_kernel(mode, s0, prev, xr, vr, forces, shift, prm, a, b, powers, reach, steps,
                 pwp, track_wp, track_w, warm, budget, deadline, stop, use_bound):
    """Solve one MPC step exactly.

    Parameters
    ----------
    mode : int
        ``MODE_TRACKING`` (MPC1) or ``MODE_ENERGY`` (MPC2).
    prm : ndarray
        (energy weight, throttle weight ``energy weight * kt * T_s``, tracking weight,
        W2, delta).
    warm : ndarray of int
        0-based warm-start sequence, the first incumbent.
    budget : int
        Node budget.
    deadline : float
        Stop at this ``time.perf_counter()`` time (``inf``: never).
    stop : ndarray of int64, shape (1,)
        Stop as soon as it is non-zero (another thread may set it).

    Returns
    -------
    best, value, nodes, lower, reason, infeasible, least_violation
        ``value`` is the objective (J1, or J2 within the band widened by the least
        violation when ``infeasible``); ``lower`` a proven lower bound on it; ``reason``
        indexes ``STOP_REASONS`` (0: proven optimal).

    Notes
    -----
    MPC2 runs up to three searches: energy within the band; if none meets it, the least
    largest violation (mode 2); then energy within the band widened by that violation.
    """
    coef = np.zeros((xr.shape[0] + 1, 6))
    if mode == MODE_TRACKING and use_bound:
        coef = _prepare_tracking(xr, vr, track_wp, track_w)
    phase, params, start = mode, prm, warm
    nodes, infeasible, least = 0, False, 0.0
    while True:
        best, value, used, lower, reason = _branch_and_bound(
            phase, s0, prev, xr, vr, forces, shift, params, a, b, powers, reach, steps, pwp,
            coef, start, budget - nodes, deadline, stop, use_bound)
        complete = reason == _DONE
        nodes += used
        if phase == MODE_ENERGY and value == np.inf and complete and not infeasible:
            infeasible = True  # no sequence meets the band: least violation first
            phase = MODE_VIOLATION
            continue
        if phase == MODE_VIOLATION:
            least = value
            params = prm.copy()
            params[4] = prm[4] + least + VIOLATION_TIE_M
            if complete:  # then the least energy within the widened band
                phase, start = MODE_ENERGY, best
                continue
            value = _path_value(MODE_ENERGY, s0, prev, best, xr, vr, forces, shift, params,
                                a, b)
            lower = 0.0
        return best, value, nodes, lower, reason, infeasible, least
