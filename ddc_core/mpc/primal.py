"""Stage arithmetic of the exact MPC solver and its primal heuristics.

:func:`stage` is the one place where a step's prediction and cost are computed: the
search (:mod:`ddc_core.mpc.exact`), :func:`path_value` and the heuristics all use it,
so an incumbent's value is exactly what the search would compute for it. The
heuristics find good sequences early, which is what lets the search prune: they
change how soon the optimum is met, never the answer (which the search still proves).

:func:`best_hold` is the one "hold level k to the end, stop early" loop. It is compiled
twice from one definition: ``best_hold``, called by the heuristics, and
``best_hold_inline``, inlined into the search's per-child try (MPC2), which runs for every
kept child of every node and so should not pay for a call each time.

* :func:`hold_tails`: the warm start's first j levels, then one level held to the end.
* :func:`two_holds`: one level held for m samples, then another to the end (the shape
  of most MPC2 optima after a disturbance; the search runs it once it has not finished
  after ``TWO_HOLDS_AFTER_NODES`` nodes).
"""

from __future__ import annotations

import sys

import numba
import numpy as np

from ..numba_cache import drop_stale, kernels_of
from . import bounds, clock
from .bounds import MODE_TRACKING, MODE_VIOLATION
from .clock import CHECK_WORK, expired

__all__ = [
    "stage",
    "path_value",
    "best_hold",
    "best_hold_inline",
    "hold_tails",
    "two_holds",
    "TWO_HOLDS_AFTER_NODES",
]

# Nodes after which an unfinished search tries two_holds (once).
TWO_HOLDS_AFTER_NODES = 512


@numba.njit(cache=True, nogil=True)
def stage(mode, x, v, f, kp, k, x_ref, v_ref, shift, prm, g, a, b):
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
def path_value(mode, s0, prev, seq, xr, vr, forces, shift, prm, a, b):
    """Cost of one sequence (0-based levels) by the same stage arithmetic as the search."""
    x, v, g, kp = s0[0], s0[1], 0.0, prev
    for d in range(seq.shape[0]):
        k = seq[d]
        x, v, g = stage(mode, x, v, forces[k], kp, k, xr[d], vr[d], shift, prm, g, a, b)
        kp = k
    return g


def _best_hold(mode, x, v, g, kp, t0, first, last, skip, inc, xr, vr, forces, shift, prm, a, b):
    """The best level in ``first..last-1`` (but ``skip``) to hold over samples ``t0..N-1``
    after state (x, v), partial cost ``g`` and level ``kp``: (level, its cost), or (-1,
    ``inc``) when none is below ``inc``. Each try stops as soon as its partial cost is not
    below the best so far."""
    best = -1
    for k in range(first, last):
        if k == skip:
            continue
        xk, vk, gk, kk = x, v, g, kp
        for t in range(t0, xr.shape[0]):
            xk, vk, gk = stage(mode, xk, vk, forces[k], kk, k, xr[t], vr[t], shift, prm, gk, a, b)
            kk = k
            if not gk < inc:
                break
        if gk < inc:
            best, inc = k, gk
    return best, inc


# One definition, two compiled forms (see the module's docstring); the inlined one is never
# compiled on its own, so the two never share a cache entry.
best_hold = numba.njit(cache=True, nogil=True)(_best_hold)
best_hold_inline = numba.njit(cache=True, nogil=True, inline="always")(_best_hold)


@numba.njit(cache=True, nogil=True)
def hold_tails(mode, s0, prev, warm, xr, vr, forces, shift, prm, a, b, deadline, stop):
    """The warm start, or a better sequence: its first j levels, then one level held.

    A primal heuristic (it changes how soon the search meets good sequences, never the
    answer): every j = 0..N-1 and level, each stopped as soon as its partial cost is
    not below the best so far; O(K N^2) at worst. After each j (O(K N)) it stops once
    :func:`~ddc_core.mpc.clock.expired` (j = 0 always runs). Returns (sequence, its
    value), the value by the search's own arithmetic.
    """
    n = warm.shape[0]
    best = warm.copy()
    inc = path_value(mode, s0, prev, warm, xr, vr, forces, shift, prm, a, b)
    x, v, g, kp = s0[0], s0[1], 0.0, prev
    for j in range(n):
        k, inc = best_hold(
            mode, x, v, g, kp, j, 0, forces.shape[0], -1, inc, xr, vr, forces, shift, prm, a, b
        )
        if k >= 0:
            best[:j] = warm[:j]
            best[j:] = k
        k = warm[j]
        x, v, g = stage(mode, x, v, forces[k], kp, k, xr[j], vr[j], shift, prm, g, a, b)
        kp = k
        if not g < inc:  # no longer prefix of the warm start can do better
            break
        if expired(deadline, stop):
            break
    return best, inc


@numba.njit(cache=True, nogil=True)
def two_holds(mode, s0, prev, best, inc, xr, vr, forces, shift, prm, a, b, deadline, stop):
    """Improve on ``inc``: one level held for m = 1..N-1 samples, then another to the end.

    Every candidate stops as soon as its partial cost is not below the best so far;
    O(K^2 N^2) at worst. It stops once :func:`~ddc_core.mpc.clock.expired`, looked at
    first and then whenever the candidates tried since the last look could have cost
    ``CHECK_WORK`` stage evaluations. A better sequence is written into ``best``;
    returns its value (``inc`` when none was better).
    """
    n, levels = xr.shape[0], forces.shape[0]
    work = 0
    for k1 in range(levels):
        x, v, g, kp = s0[0], s0[1], 0.0, prev
        for m in range(1, n):
            if work <= 0:
                if expired(deadline, stop):
                    return inc
                work = CHECK_WORK
            work -= levels * (n - m + 1)
            x, v, g = stage(
                mode, x, v, forces[k1], kp, k1, xr[m - 1], vr[m - 1], shift, prm, g, a, b
            )
            kp = k1
            if not g < inc:
                break
            k2, inc = best_hold(
                mode, x, v, g, k1, m, 0, levels, k1, inc, xr, vr, forces, shift, prm, a, b
            )
            if k2 >= 0:
                best[:m] = k1
                best[m:] = k2
    return inc


# numba checks a cached kernel against this file only; these kernels compile in
# kernels of the modules below.
drop_stale(kernels_of(sys.modules[__name__]), [bounds, clock])
