"""Exact solver of the MPC integer problem: depth-first branch and bound in numba.

The tree has one level per horizon step; a node at depth d fixes ``k_1..k_d`` and
carries the predicted state ``s_d`` and the exact partial cost ``g_d`` (the sum of the
stage costs of samples 1..d, computed by :func:`~ddc_core.mpc.primal.stage` like the
leaves). Every stage cost is non-negative, so ``g_d`` already bounds the subtree; the
bound adds an admissible cost-to-go (:mod:`ddc_core.mpc.bounds`): for MPC1 (mode 0) the
tracking cost over unbounded and over boxed continuous forces, the least velocity error
plus throttling and, with W1 > 0, hold-or-shift (and, for a child about to be expanded,
hold-or-two-shifts); for MPC2 (mode 1) band reachability, a forced shift and the least
throttling; for MPC2's phase 1 (mode 2, only when no sequence meets the band) the least
largest violation.

Children are all K levels, bounded, filtered against the incumbent and visited
best-bound first. The incumbent starts from the warm start (the shifted previous
solution) or a better sequence of :func:`~ddc_core.mpc.primal.hold_tails`; in MPC2
every kept child also tries holding its level to the end, and a search not finished after
``TWO_HOLDS_AFTER_NODES`` nodes tries :func:`~ddc_core.mpc.primal.two_holds` once. A
node is pruned when its bound is not below the incumbent; since bounds never exceed the
true subtree minimum, the search proves optimality when it finishes.
Under a node budget it stops early and reports the least bound of the unexplored nodes;
so it does at a wall-clock deadline or when a caller sets the shared stop flag (the
kernels release the GIL, so another thread can set it). Every loop of the solver looks
at both (:func:`~ddc_core.mpc.clock.expired`) after at most ``CHECK_WORK`` stage
evaluations of work: the search counts K times a node's remaining samples for its
expansion plus what the two-shift bound reports; the bound preparation looks before each
depth, the heuristics between their candidates and the two-shift bound inside itself.
So the work done after a deadline is bounded by construction, whatever the horizon;
without a deadline the clock is never read.
"""

from __future__ import annotations

import sys

import numba
import numpy as np

from ..numba_cache import drop_stale, kernels_of
from . import bounds, clock, primal
from .bounds import (
    MODE_ENERGY,
    MODE_TRACKING,
    MODE_VIOLATION,
    band_to_go,
    hold_or_shift,
    hold_or_two_shifts,
    prepare_tracking,
    reach_to_go,
    tracking_to_go,
)
from .clock import CHECK_WORK, expired
from .primal import (
    TWO_HOLDS_AFTER_NODES,
    best_hold_inline,
    hold_tails,
    path_value,
    stage,
    two_holds,
)

__all__ = [
    "MODE_TRACKING",
    "MODE_ENERGY",
    "MODE_VIOLATION",
    "solve_kernel",
    "VIOLATION_TIE_M",
    "STOP_REASONS",
    "CHECK_WORK",
    "BAD_WARM_START",
]

# Sequences whose largest violation is within this of the least are tied (MPC2 phase 2).
VIOLATION_TIE_M = 1e-9
# Why a search ended, by the kernel's code: proven, node budget, deadline, stop flag.
STOP_REASONS = (None, "node_budget", "time_budget", "cancelled")
_DONE, _NODES, _TIME, _CANCELLED = 0, 1, 2, 3
# The kernel's reason code for a warm start with a level outside 1..K (nothing solved).
BAD_WARM_START = -1


@numba.njit(cache=True, nogil=True)
def _expand(
    mode,
    d,
    n,
    x,
    v,
    kp,
    g,
    inc,
    xr,
    vr,
    forces,
    shift,
    min_shift,
    prm,
    a,
    b,
    powers,
    reach,
    steps,
    pwp,
    coef,
    use_bound,
    cand,
    bnd,
    cx,
    cv,
    cg,
    seq,
    best,
):
    """Bound every child of the node at depth d; keep those below ``inc``, sorted.

    For MPC2, each kept child also tries the sequence that holds its level to the end
    (the prefix ``seq[:d]``, then the child's level), stopped as soon as its partial
    cost is not below ``inc``; a better one becomes the incumbent (``best``). (For MPC1
    it finds nothing the search does not, and would cost time at every node.) Returns the
    count of kept children and the incumbent's value.
    """
    count = 0
    last = d + 1 == n
    # MPC1's box bound costs O(R) a child and seldom prunes unless the reference leaves
    # what the drive can reach: computed for the children only when, from this node, it
    # beats the quadratic bound.
    box = (
        use_bound
        and mode == MODE_TRACKING
        and not last
        and reach_to_go(d, n, x, v, xr, vr, prm, powers, reach)
        > tracking_to_go(d, n, x, v, pwp, coef, prm[2])
    )
    for k in range(forces.shape[0]):
        f = forces[k]
        x1, v1, cost = stage(mode, x, v, f, kp, k, xr[d], vr[d], shift, prm, g, a, b)
        if not cost < inc:
            continue
        bound = cost
        if use_bound and not last:
            if mode == MODE_TRACKING:
                to_go = tracking_to_go(d + 1, n, x1, v1, pwp, coef, prm[2])
                if box and cost + to_go < inc:
                    to_go = max(to_go, reach_to_go(d + 1, n, x1, v1, xr, vr, prm, powers, reach))
                if prm[0] > 0.0 and cost + to_go < inc:
                    to_go = max(
                        to_go,
                        hold_or_shift(
                            d + 1,
                            n,
                            x1,
                            v1,
                            f,
                            prm[0] * min_shift[k],
                            inc - cost,
                            xr,
                            vr,
                            prm,
                            powers,
                            steps,
                            pwp,
                            coef,
                        ),
                    )
                bound += to_go
            else:
                extra, must_shift = band_to_go(
                    mode, d + 1, n, x1, v1, f, xr, prm, powers, reach, steps
                )
                if mode == MODE_VIOLATION:
                    bound = max(bound, extra)
                elif extra < 0.0:
                    continue
                else:
                    bound += extra + (prm[0] * min_shift[k] if must_shift else 0.0)
        if bound < inc and not last and mode != MODE_TRACKING:  # MPC2: hold it to the end
            held, inc = best_hold_inline(
                mode, x1, v1, cost, k, d + 1, k, k + 1, -1, inc, xr, vr, forces, shift, prm, a, b
            )
            if held >= 0:
                best[:d] = seq[:d]
                best[d:] = k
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
    return count, inc


@numba.njit(cache=True, nogil=True)
def _branch_and_bound(
    mode,
    s0,
    prev,
    xr,
    vr,
    forces,
    shift,
    prm,
    a,
    b,
    powers,
    reach,
    steps,
    pwp,
    coef,
    warm,
    budget,
    deadline,
    stop,
    use_bound,
):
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
    best, inc = hold_tails(mode, s0, prev, warm, xr, vr, forces, shift, prm, a, b, deadline, stop)
    d = 0
    expand = True
    nodes = 0
    reason = _DONE
    work = 0
    two_shifts = use_bound and mode == MODE_TRACKING and prm[0] > 0.0
    least_shift = min_shift.min()
    while d >= 0:
        if expand:  # the only call site, which keeps compile time down
            ncand[d], inc = _expand(
                mode,
                d,
                n,
                node_x,
                node_v,
                node_level,
                node_cost,
                inc,
                xr,
                vr,
                forces,
                shift,
                min_shift,
                prm,
                a,
                b,
                powers,
                reach,
                steps,
                pwp,
                coef,
                use_bound,
                cand,
                bnd,
                cx,
                cv,
                cg,
                seq,
                best,
            )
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
        if work <= 0:  # on the first node, then every CHECK_WORK stage evaluations
            work = CHECK_WORK
            if expired(deadline, stop):
                reason = _CANCELLED if stop[0] != 0 else _TIME
                break
        work -= levels * (n - d)  # the expansion to come bounds K children over n - d
        nodes += 1
        if nodes == TWO_HOLDS_AFTER_NODES:  # not a quick proof: look for a better incumbent
            inc = two_holds(
                mode, s0, prev, best, inc, xr, vr, forces, shift, prm, a, b, deadline, stop
            )
        k = cand[d, pos[d]]
        if two_shifts and d < n - 1:  # the costlier bound, only for a child to expand
            to_go, evals = hold_or_two_shifts(
                d + 1,
                n,
                cx[d, k],
                cv[d, k],
                k,
                forces,
                shift,
                min_shift[k],
                least_shift,
                inc - cg[d, k],
                xr,
                vr,
                prm,
                powers,
                steps,
                pwp,
                coef,
                deadline,
                stop,
            )
            work -= evals
            if not cg[d, k] + to_go < inc:
                pos[d] += 1
                continue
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
def solve_kernel(
    mode,
    s0,
    prev,
    xr,
    vr,
    forces,
    shift,
    prm,
    a,
    b,
    powers,
    reach,
    steps,
    pwp,
    track_wp,
    track_w,
    warm,
    budget,
    deadline,
    stop,
    use_bound,
):
    """Solve one MPC step exactly.

    Parameters
    ----------
    mode : int
        ``MODE_TRACKING`` (MPC1) or ``MODE_ENERGY`` (MPC2).
    prev : int
        The applied level, 0-based.
    prm : ndarray
        (energy weight, throttle weight ``energy weight * kt * T_s``, tracking weight,
        W2, delta).
    warm : ndarray of int
        1-based warm-start sequence, the first incumbent.
    budget : int
        Node budget.
    deadline : float
        Stop at this :func:`~ddc_core.mpc.clock.now_s` time (``inf``: never; the clock is
        not read).
    stop : ndarray of int64, shape (1,)
        Stop as soon as it is non-zero (another thread may set it).

    Returns
    -------
    levels, value, violation, nodes, lower, reason, infeasible
        ``levels`` 1-based; ``value`` its objective (J1, or J2 within the band widened by
        the least violation when ``infeasible``; J2 ignoring the band when stopped before
        any sequence met it); ``violation`` its largest band violation (MPC2); ``lower`` a
        proven lower bound on the optimum (``value`` when proven); ``reason`` indexes
        ``STOP_REASONS`` (0: proven optimal), or is ``BAD_WARM_START``; ``infeasible``
        only when the search proved that no sequence meets the band (a stop before any
        in-band sequence was found leaves it False, with ``violation`` > 0).

    Notes
    -----
    MPC2 runs up to three searches: energy within the band; if none meets it, the least
    largest violation (mode 2); then energy within the band widened by that violation.
    Everything after the search is O(N), so a stop by time returns within microseconds.
    A deadline reached while the coefficients of the quadratic bound are prepared leaves
    the search without the cost-to-go bounds (its lower bound is then the least partial
    cost of the root's children: admissible, and weak).
    """
    start = warm - 1
    for level in start:
        if level < 0 or level >= forces.shape[0]:
            return warm, np.nan, 0.0, 0, np.nan, BAD_WARM_START, False
    coef = np.zeros((xr.shape[0] + 1, 7))
    if mode == MODE_TRACKING and use_bound:
        coef, use_bound = prepare_tracking(
            xr, vr, track_wp, track_w, prm[1], prm[2], deadline, stop
        )  # cut: partial costs only
    phase, params = mode, prm
    nodes, infeasible, least = 0, False, 0.0
    while True:
        best, value, used, lower, reason = _branch_and_bound(
            phase,
            s0,
            prev,
            xr,
            vr,
            forces,
            shift,
            params,
            a,
            b,
            powers,
            reach,
            steps,
            pwp,
            coef,
            start,
            budget - nodes,
            deadline,
            stop,
            use_bound,
        )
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
            value = path_value(MODE_ENERGY, s0, prev, best, xr, vr, forces, shift, params, a, b)
            lower = 0.0
        elif value == np.inf:  # stopped before any sequence met the band
            least = path_value(MODE_VIOLATION, s0, prev, best, xr, vr, forces, shift, prm, a, b)
            params = prm.copy()
            params[4] = np.inf
            value = path_value(MODE_ENERGY, s0, prev, best, xr, vr, forces, shift, params, a, b)
            lower = 0.0  # not infeasible: the band may be met, the search did not get there
        return (
            best + 1,
            value,
            least,
            nodes,
            value if complete else min(lower, value),
            reason,
            infeasible,
        )


# numba checks a cached kernel against this file only; these kernels compile in
# kernels of the modules below.
drop_stale(kernels_of(sys.modules[__name__]), [primal, bounds, clock])
