"""Real-time benchmark: cold steps, the N = 50 closed loop, the N = 5 closed-loop median.

Behind ``ddc bench --cold`` and ``benchmarks/solver.py --cold``; every figure below comes
out of one run (``--quick``: smaller counts, for a smoke test):

* **cold**: ``COLD_COUNT`` seeded random problems (:mod:`ddc_core.mpc.cold`, seed
  ``COLD_SEED``) per case, N = 10 and 20 at T_s = 0.1 s, each solved exactly from "hold
  the previous level"; wall time of ``solve_exact`` first and best of ``RETIME`` (the
  solver's own time without the interference of other processes), nodes, proofs.
* **N = 50 closed loop**: T_s = 0.02 s, T_H = 1 s on the default trajectory, MPC1
  (W1 = 0, 1e-5) and MPC2 (delta = 1, 3 mm), ideal and hydraulic plants, exact and with
  ``time_budget_s = BUDGET_S``: solve and whole-step times, proven share, worst gap,
  budget overruns (and how many of them the thread spent waiting for its core:
  ``budget_overruns_descheduled``). The runs "without a budget" (ideal plant only, to
  keep the run short) stop a step at ``EXACT_CAP_S`` so that the benchmark ends (MPC1
  with W1 = 0 at N = 50 is not provable in seconds per step); a step stopped there
  counts as not proven.
* **N = 5 closed loop** (T_s = 0.1 s): the median solve time of the earlier target.
* **SCIP** side by side on a few cold N = 8 problems, when pyscipopt is installed.
"""

from __future__ import annotations

import time

import numpy as np

from ..config import Mpc1Config, Mpc2Config, SimulationConfig, SystemConfig
from ..mpc import MpcModel
from ..mpc.cold import cold_problems
from ..mpc.scip import scip_available, solve_scip
from ..simulation import simulate
from ..units import MS_PER_S

__all__ = [
    "COLD_CASES",
    "LOOP_CASES",
    "COLD_SEED",
    "COLD_COUNT",
    "BUDGET_S",
    "run_realtime_benchmark",
    "format_realtime_table",
]

COLD_CASES = {
    "MPC1 W1=0": {"kind": "mpc1", "w1": 0.0},
    "MPC1 W1=1e-5": {"kind": "mpc1", "w1": 1e-5},
    "MPC1 W1=5e-5": {"kind": "mpc1", "w1": 5e-5},
    "MPC2 delta=1mm": {"kind": "mpc2", "delta_m": 1e-3},
    "MPC2 delta=3mm": {"kind": "mpc2", "delta_m": 3e-3},
    "MPC2 delta=5mm": {"kind": "mpc2", "delta_m": 5e-3},
}
LOOP_CASES = {
    name: COLD_CASES[name]
    for name in ("MPC1 W1=0", "MPC1 W1=1e-5", "MPC2 delta=1mm", "MPC2 delta=3mm")
}
COLD_SEED = 0
COLD_COUNT = 200
RETIME = 3
BUDGET_S = 0.02
EXACT_CAP_S = 0.03  # per step, the closed-loop runs without a budget
SCIP_TIME_LIMIT_S = 30.0
# N: max solve time limit (s) of cold problems.
COLD_TARGETS = {10: 10e-3, 20: 100e-3}
LOOP_MEDIAN_TARGET_S = 20e-6  # N = 5 closed loop
PROVEN_SHARE_TARGET = 0.99  # N = 50 with the budget
SCIP_HORIZON = 8


def _config(controller: dict, n: int, sample_time_s: float = 0.1):
    cls = Mpc1Config if controller["kind"] == "mpc1" else Mpc2Config
    return cls.model_validate(
        controller | {"sample_time_s": sample_time_s, "horizon_s": round(sample_time_s * n, 10)}
    )


def _timed(problem, repeats: int = 1):
    best, result = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = problem.solve_exact()
        best = min(best, time.perf_counter() - t0)
    return best, result


def _cold_row(name: str, n: int, count: int) -> dict:
    model = MpcModel(SystemConfig(), _config(COLD_CASES[name], n))
    problems = cold_problems(model, count, seed=COLD_SEED)
    problems[0].solve_exact(node_budget=1)  # load the kernel
    first, best, nodes, proven, infeasible = [], [], [], 0, 0
    for problem in problems:
        seconds, result = _timed(problem)
        first.append(seconds)
        best.append(min(seconds, _timed(problem, RETIME - 1)[0]))
        nodes.append(result.nodes)
        proven += result.optimal
        infeasible += result.infeasible
    first_a, best_a = np.array(first), np.array(best)
    return {
        "case": name,
        "horizon_steps": n,
        "problems": count,
        "proven": proven,
        "infeasible": infeasible,
        "median_s": float(np.median(first_a)),
        "p99_s": float(np.percentile(first_a, 99)),
        "max_s": float(first_a.max()),
        "retimed_median_s": float(np.median(best_a)),
        "retimed_max_s": float(best_a.max()),
        "nodes_median": float(np.median(nodes)),
        "nodes_max": int(max(nodes)),
        "worst_problem": int(np.argmax(best_a)),
    }


def _loop(controller: dict, n: int, sample_time_s: float, plant: str, duration_s: float | None):
    config = SimulationConfig.model_validate(
        {
            "controller": _config(controller, n, sample_time_s).model_dump(),
            "plant": {"kind": plant},
            "duration_s": duration_s,
        }
    )
    return simulate(config)


def _loop_row(name: str, plant: str, budget_s: float | None, duration_s: float | None) -> dict:
    result = _loop(
        LOOP_CASES[name] | {"time_budget_s": budget_s or EXACT_CAP_S}, 50, 0.02, plant, duration_s
    )
    c, m = result.metrics.controller, result.metrics
    return {
        "case": name,
        "plant": plant,
        "time_budget_s": budget_s,
        "status": result.status,
        "steps": c["steps"],
        "solve_median_s": c["solve_time_median_s"],
        "solve_max_s": c["solve_time_max_s"],
        "step_max_s": c["step_time_max_s"],
        "nodes_max": c["nodes_max"],
        "proven_share": c["proven_optimal_share"],
        "worst_gap": c["worst_gap"],
        "budget_overruns": c["budget_overruns"] if budget_s else None,
        "budget_overruns_descheduled": (c["budget_overruns_descheduled"] if budget_s else None),
        "infeasible_steps": c["infeasible_steps"],
        "e_rms_mm": m.e_rms_mm,
        "p_used_kw": m.p_used_kw,
    }


def _scip_rows(count: int) -> list[dict]:
    rows = []
    for name in ("MPC1 W1=1e-5", "MPC2 delta=3mm"):
        model = MpcModel(SystemConfig(), _config(COLD_CASES[name], SCIP_HORIZON))
        for i, problem in enumerate(cold_problems(model, count, seed=COLD_SEED)):
            exact_s, exact = _timed(problem)
            t0 = time.perf_counter()
            scip = solve_scip(problem, time_limit_s=SCIP_TIME_LIMIT_S)
            scip_s = time.perf_counter() - t0
            if exact.infeasible:  # SCIP must not find a sequence inside the band
                consistent = scip.infeasible or scip.violation_m > 0
            else:  # SCIP's sequence is never better, its dual bound never above
                consistent = exact.cost <= scip.cost * (
                    1 + 1e-12
                ) and not scip.lower_bound > exact.cost * (1 + 1e-6)
            rows.append(
                {
                    "case": name,
                    "problem": i,
                    "horizon_steps": SCIP_HORIZON,
                    "exact_s": exact_s,
                    "scip_s": scip_s,
                    "scip_proven": scip.optimal or scip.infeasible,
                    "infeasible": exact.infeasible,
                    "consistent": bool(consistent),
                    "same_optimum": bool(
                        scip.optimal and abs(scip.cost - exact.cost) <= 1e-6 * abs(exact.cost)
                    ),
                }
            )
    return rows


def run_realtime_benchmark(quick: bool = False, progress=None) -> dict:
    """Run it; ``quick``: 50 cold problems per case, 10 s closed loops, 1 SCIP problem."""
    say = progress or (lambda message: None)
    count = 50 if quick else COLD_COUNT
    duration = 10.0 if quick else None
    cold = []
    for n in COLD_TARGETS:
        for name in COLD_CASES:
            say(f"cold N={n} {name}")
            cold.append(_cold_row(name, n, count))
    loop = []
    for plant in ("ideal", "hydraulic"):
        for name in LOOP_CASES:
            for budget in (None, BUDGET_S) if plant == "ideal" else (BUDGET_S,):
                say(f"N=50 {name} {plant} budget={budget}")
                loop.append(_loop_row(name, plant, budget, duration))
    warm = []
    for name, controller in LOOP_CASES.items():
        say(f"N=5 closed loop {name}")
        c = _loop(controller, 5, 0.1, "ideal", duration).metrics.controller
        warm.append(
            {
                "case": name,
                "solve_median_s": c["solve_time_median_s"],
                "solve_max_s": c["solve_time_max_s"],
                "steps": c["steps"],
            }
        )
    scip = []
    if scip_available():
        say("SCIP side by side")
        scip = _scip_rows(1)
    report = {
        "quick": quick,
        "cold_seed": COLD_SEED,
        "cold_count": count,
        "budget_s": BUDGET_S,
        "exact_cap_s": EXACT_CAP_S,
        "cold": cold,
        "n50": loop,
        "n5": warm,
        "scip": scip,
    }
    report["targets"] = _targets(report)
    return report


def _check(what: str, value, limit, met: bool) -> dict:
    return {"what": what, "value": value, "limit": limit, "met": bool(met)}


def _targets(report: dict) -> list[dict]:
    checks = []
    for n, limit in COLD_TARGETS.items():
        rows = [r for r in report["cold"] if r["horizon_steps"] == n]
        worst = max(r["max_s"] for r in rows)
        retimed = max(r["retimed_max_s"] for r in rows)
        checks.append(_check(f"cold N={n} max solve (first)", worst, limit, worst <= limit))
        checks.append(
            _check(f"cold N={n} max solve (best of {RETIME})", retimed, limit, retimed <= limit)
        )
        unproven = sum(r["problems"] - r["proven"] for r in rows)
        checks.append(_check(f"cold N={n} every problem proven", unproven, 0, unproven == 0))
    budgeted = [r for r in report["n50"] if r["time_budget_s"] is not None]
    overruns = sum(r["budget_overruns"] for r in budgeted)
    checks.append(_check("N=50 with budget: steps over the budget", overruns, 0, overruns == 0))
    share = min(r["proven_share"] for r in budgeted)
    checks.append(
        _check(
            "N=50 with budget: least proven share",
            share,
            PROVEN_SHARE_TARGET,
            share >= PROVEN_SHARE_TARGET,
        )
    )
    median = max(r["solve_median_s"] for r in report["n5"])
    checks.append(
        _check(
            "N=5 closed loop: largest median solve",
            median,
            LOOP_MEDIAN_TARGET_S,
            median <= LOOP_MEDIAN_TARGET_S,
        )
    )
    if report["scip"]:
        rows = report["scip"]
        consistent = sum(r["consistent"] for r in rows)
        checks.append(
            _check(
                "SCIP: no better sequence, no higher bound",
                consistent,
                len(rows),
                consistent == len(rows),
            )
        )
        proven = [r for r in rows if r["scip_proven"] and not r["infeasible"]]
        same = sum(r["same_optimum"] for r in proven)
        checks.append(
            _check(
                "SCIP: same optimum where SCIP proved one", same, len(proven), same == len(proven)
            )
        )
    return checks


def _ms(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds * MS_PER_S:,.3f}"


def _overruns(row: dict) -> str:
    if row["budget_overruns"] is None:
        return "-"
    return f"{row['budget_overruns']} ({row['budget_overruns_descheduled']})"


def format_realtime_table(report: dict) -> str:
    """The report as Markdown tables (times in ms)."""
    lines = [
        f"Cold problems: {report['cold_count']} per case, seed {report['cold_seed']}, "
        "T_s = 0.1 s, exact (no budget)",
        "",
        "| N | case | median / p99 / max ms | best-of-3 median / max ms | nodes med/max "
        "| proven | infeasible |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["cold"]:
        lines.append(
            f"| {r['horizon_steps']} | {r['case']} | {_ms(r['median_s'])} / {_ms(r['p99_s'])}"
            f" / {_ms(r['max_s'])} | {_ms(r['retimed_median_s'])} / "
            f"{_ms(r['retimed_max_s'])} | {r['nodes_median']:.0f}/{r['nodes_max']} | "
            f"{r['proven']}/{r['problems']} | {r['infeasible']} |"
        )
    lines += [
        "",
        "Closed loop, N = 50 (T_s = 0.02 s, T_H = 1 s), default trajectory",
        "",
        "| case | plant | budget | steps | solve median / max ms | step max ms "
        "| nodes max | proven | worst gap | over budget (descheduled) | e_rms mm "
        "| P_used kW |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["n50"]:
        budget = (
            f"none (cap {report['exact_cap_s'] * MS_PER_S:g} ms)"
            if r["time_budget_s"] is None
            else f"{r['time_budget_s'] * MS_PER_S:g} ms"
        )
        lines.append(
            f"| {r['case']} | {r['plant']} | {budget} | {r['steps']} | "
            f"{_ms(r['solve_median_s'])} / {_ms(r['solve_max_s'])} | {_ms(r['step_max_s'])} |"
            f" {r['nodes_max']} | {100 * r['proven_share']:.2f} % | {r['worst_gap']:.2e} | "
            f"{_overruns(r)} | "
            f"{r['e_rms_mm']:.3f} | {r['p_used_kw']:.2f} |"
        )
    lines += ["", "| N = 5 closed loop (T_s = 0.1 s) | solve median us | max us |", "|---|---|---|"]
    lines += [
        f"| {r['case']} | {r['solve_median_s'] * 1e6:.1f} | {r['solve_max_s'] * 1e6:.0f} |"
        for r in report["n5"]
    ]
    if report["scip"]:
        lines += [
            "",
            "| SCIP, cold N = 8 | problem | exact ms | SCIP s | SCIP proved "
            "| same optimum | consistent |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['case']} | {r['problem']} | {_ms(r['exact_s'])} | "
            f"{r['scip_s']:.2f} | {'yes' if r['scip_proven'] else 'no (time limit)'} | "
            f"{'infeasible' if r['infeasible'] else 'yes' if r['same_optimum'] else '-'}"
            f" | {'yes' if r['consistent'] else 'NO'} |"
            for r in report["scip"]
        ]
    lines += ["", "| target | value | limit | met |", "|---|---|---|---|"]
    for c in report["targets"]:
        value, limit = c["value"], c["limit"]
        shown = (
            f"{value * MS_PER_S:,.3f} ms"
            if isinstance(value, float) and isinstance(limit, float) and limit < 0.5
            else f"{value:g}"
        )
        limit_shown = (
            f"{limit * MS_PER_S:g} ms" if isinstance(limit, float) and limit < 0.5 else f"{limit:g}"
        )
        lines.append(f"| {c['what']} | {shown} | {limit_shown} | {'yes' if c['met'] else 'NO'} |")
    return "\n".join(lines)
