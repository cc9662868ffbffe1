"""An independent check of the exact solver: the same step problem as an MIQP for SCIP.

Needs the optional ``pyscipopt`` (``pip install ddc[scip]``). The formulation shares
nothing with the branch and bound but the problem data: binaries ``z[n, k]`` pick one
level per step; the force and so the predicted states are linear in them; the shift
loss is the convex quadratic ``sum_i 0.5 V_i(x_0) / beta (P_i,n - P_i,n-1)^2`` in the
chamber pressures ``P_i,n = sum_k p_i(k) z[n, k]`` (eq. 15-16, the shift table's own
definition); the throttling ``|v_n|^3`` is bounded below through ``w_n >= |v_n|``,
``t_n >= w_n^3``; MPC2's band is two linear rows per sample. The objective sits in an
epigraph variable (SCIP wants a linear objective).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..levels import chamber_volumes
from ..units import MM_PER_M
from .problem import MpcProblem, SolveResult

__all__ = ["solve_scip", "scip_available"]


def scip_available() -> bool:
    """True when pyscipopt can be imported."""
    try:
        import pyscipopt  # noqa: F401
    except ImportError:
        return False
    return True


def solve_scip(
    problem: MpcProblem, time_limit_s: float = 60.0, relative_gap: float = 1e-9
) -> SolveResult:
    """Solve one step's problem with SCIP.

    Parameters
    ----------
    problem : MpcProblem
    time_limit_s : float
        SCIP's time limit.
    relative_gap : float
        SCIP's ``limits/gap``.

    Returns
    -------
    SolveResult
        ``solver="scip"``; ``cost``/``violation_m`` are those of SCIP's sequence by
        :meth:`MpcProblem.evaluate`; ``lower_bound`` is SCIP's dual bound; ``optimal``
        when SCIP proved it; ``infeasible`` when SCIP proved the MPC2 band infeasible.
    """
    try:
        from pyscipopt import Model, quicksum
    except ImportError as error:
        raise RuntimeError("solve_scip needs pyscipopt: pip install pyscipopt") from error
    m = problem.model
    n, levels = m.horizon_steps, m.level_count
    we, ct, wt, w2, band = problem.parameters()
    mpa = m.levels.pressures_pa / 1e6  # (K, chambers), MPa
    weights = (
        0.5 * chamber_volumes(m.system, float(problem.state[0])) / m.system.bulk_modulus_pa * 1e12
    )  # J per MPa^2
    scip = Model("ddc-mpc-step")
    scip.hideOutput()
    scip.setParam("limits/time", float(time_limit_s))
    scip.setParam("limits/gap", float(relative_gap))
    # (coefficient, variable) pairs of the objective; states in mm and mm/s.
    terms: list[tuple[float, Any]] = []
    picks: list[list[Any]] = []
    previous: list[Any] = [float(p) for p in mpa[problem.previous_level - 1]]
    position: Any = MM_PER_M * float(problem.state[0])
    velocity: Any = MM_PER_M * float(problem.state[1])
    for step in range(n):
        pick = [scip.addVar(vtype="B") for _ in range(levels)]
        picks.append(pick)
        scip.addCons(quicksum(pick) == 1)
        force = quicksum(float(m.forces_n[k]) * pick[k] for k in range(levels))
        x_next, v_next = scip.addVar(lb=None, ub=None), scip.addVar(lb=None, ub=None)
        scip.addCons(
            x_next == m.a[0, 0] * position + m.a[0, 1] * velocity + MM_PER_M * m.b[0] * force
        )
        scip.addCons(
            v_next == m.a[1, 0] * position + m.a[1, 1] * velocity + MM_PER_M * m.b[1] * force
        )
        position, velocity = x_next, v_next
        now = []
        for i, weight in enumerate(weights):
            pressure = scip.addVar(lb=None, ub=None)
            scip.addCons(pressure == quicksum(float(mpa[k, i]) * pick[k] for k in range(levels)))
            square = scip.addVar(lb=0.0)
            scip.addCons(square >= (pressure - previous[i]) * (pressure - previous[i]))
            terms.append((we * weight, square))
            now.append(pressure)
        previous = now
        speed, cube = scip.addVar(lb=0.0), scip.addVar(lb=0.0)
        scip.addCons(speed >= velocity)
        scip.addCons(speed >= -velocity)
        scip.addCons(cube >= speed * speed * speed)
        terms.append((ct * 1e-9, cube))
        miss = MM_PER_M * problem.x_ref_m[step] - position
        if m.kind == "mpc1":
            e_square, ev_square = scip.addVar(lb=0.0), scip.addVar(lb=0.0)
            ev = MM_PER_M * problem.v_ref_m_s[step] - velocity
            scip.addCons(e_square >= miss * miss)
            scip.addCons(ev_square >= ev * ev)
            terms += [(wt * w2 * 1e-6, e_square), (wt * 1e-6, ev_square)]
        else:
            scip.addCons(miss <= MM_PER_M * band)
            scip.addCons(miss >= -MM_PER_M * band)
    scale = 1.0 / max(c for c, _ in terms if c > 0)
    scip.setObjective(quicksum(scale * c * var for c, var in terms if c > 0), "minimize")
    scip.optimize()
    status = scip.getStatus()
    if scip.getNSols() == 0:
        hold = np.full(n, problem.previous_level)
        cost, violation = problem.evaluate(hold)
        return SolveResult(
            hold,
            float(cost[0]),
            float(violation[0]),
            False,
            float("nan"),
            0,
            status == "infeasible",
            "scip",
            None if status == "infeasible" else "time_budget",
        )
    best = scip.getBestSol()
    assert best is not None
    chosen = np.array([1 + int(np.argmax([best[var] for var in row])) for row in picks])
    cost, violation = problem.evaluate(chosen)
    return SolveResult(
        chosen,
        float(cost[0]),
        float(violation[0]),
        status == "optimal",
        float(scip.getDualbound()) / scale,
        int(scip.getNNodes()),
        False,
        "scip",
        None if status == "optimal" else "time_budget",
    )
