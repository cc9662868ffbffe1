"""Solver benchmark: exact MPC solve times in closed loop, against DE and enumeration.

For each horizon N (T_s = 0.1 s) and each case (MPC1 with W1 = 0 and 1e-5, MPC2 with
delta = 1 and 3 mm) one closed-loop run on the default trajectory (ideal plant) records
every step's solve time and node count. On a sample of those steps (evenly spaced plus
the one with the most nodes) the same problem is also solved by the paper's DE and by
exhaustive enumeration (measured where K^N is small, else estimated from the measured
cost of evaluating a block of sequences), in the same process. Finally one full MPC2 run
on the hydraulic plant gives the real-time factor. Used by ``ddc bench`` and
``benchmarks/solver.py``; results go to JSON plus a Markdown table.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from ..config import PidFsaConfig, SimulationConfig
from ..controllers.mpc import Mpc
from ..mpc import VIOLATION_TIE_M, MpcProblem
from ..simulation import simulate
from ..units import MM_PER_M

__all__ = ["CASES", "TARGETS", "run_benchmark", "format_table", "run_and_write", "default_out"]

CASES = {
    "MPC1 W1=0": {"kind": "mpc1", "w1": 0.0},
    "MPC1 W1=1e-5": {"kind": "mpc1", "w1": 1e-5},
    "MPC2 delta=1mm": {"kind": "mpc2", "delta_m": 1e-3},
    "MPC2 delta=3mm": {"kind": "mpc2", "delta_m": 3e-3},
}
# N: (median limit, max limit) in s; None where no target is set.
TARGETS = {5: (20e-6, 1e-3), 10: (None, 10e-3), 20: (None, 100e-3)}
_ENUMERATE_MAX = 15_000_000  # measure enumeration when K^N is at most this
_ESTIMATE_BLOCK = 1 << 16


class _RecordingMpc(Mpc):
    """An :class:`Mpc` that keeps every step's problem and warm start."""

    def reset(self, plant) -> None:
        super().reset(plant)
        self.problems: list[MpcProblem] = []
        self.warm_starts: list[np.ndarray | None] = []

    def step(self, t_s, state, reference) -> int:
        plan = self._plan
        level = super().step(t_s, state, reference)
        assert self.last_problem is not None
        self.problems.append(self.last_problem)
        self.warm_starts.append(None if plan is None else np.concatenate([plan[1:], plan[-1:]]))
        return level

    def retime(self, repeats: int = 3) -> np.ndarray:
        """Best of ``repeats`` re-solves of every step, same warm start: the solver's own
        time without the interference of other processes."""
        best = np.full(len(self.problems), np.inf)
        for _ in range(repeats):
            for i, (problem, warm) in enumerate(zip(self.problems, self.warm_starts, strict=False)):
                t0 = time.perf_counter()
                problem.solve_exact(warm, self.config.node_budget)
                best[i] = min(best[i], time.perf_counter() - t0)
        return best


def _closed_loop(controller: dict, n: int, duration_s: float | None):
    config = SimulationConfig.model_validate(
        {
            "controller": controller | {"horizon_s": round(0.1 * n, 10), "sample_time_s": 0.1},
            "plant": {"kind": "ideal"},
            "duration_s": duration_s,
        }
    )
    assert not isinstance(config.controller, PidFsaConfig)
    mpc = _RecordingMpc(config.controller)
    result = simulate(config, controller=mpc)
    return result, mpc


def _sample_steps(nodes: np.ndarray, count: int) -> list[int]:
    picks = set(np.linspace(0, len(nodes) - 1, count).round().astype(int).tolist())
    picks.add(int(np.argmax(nodes)))
    return sorted(picks)


def _enumeration(problem: MpcProblem, measure: bool) -> tuple[float, bool, bool]:
    """Time of enumerating all K^N sequences: (seconds, measured, agrees-with-exact)."""
    model = problem.model
    total = model.level_count**model.horizon_steps
    if measure and total <= _ENUMERATE_MAX:
        t0 = time.perf_counter()
        brute = problem.brute_force()
        elapsed = time.perf_counter() - t0
        exact = problem.solve_exact()
        agrees = abs(brute.violation_m - exact.violation_m) <= VIOLATION_TIE_M and abs(
            brute.cost - exact.cost
        ) <= 1e-9 * abs(brute.cost)
        return elapsed, True, agrees
    block = np.random.default_rng(0).integers(
        1, model.level_count + 1, size=(_ESTIMATE_BLOCK, model.horizon_steps)
    )
    t0 = time.perf_counter()
    problem.evaluate(block)
    per_sequence = (time.perf_counter() - t0) / _ESTIMATE_BLOCK
    return per_sequence * total, False, True


def _compare_on_samples(
    mpc: _RecordingMpc, samples: int, de_options: dict, measure_enumeration: bool
) -> dict:
    steps = _sample_steps(mpc.nodes_per_step, samples)
    times = mpc.solve_times_s
    de_time, de_excess, de_optimal, enum_time, enum_measured, agree = [], [], 0, [], [], True
    de_worse_band = 0
    for i in steps:
        problem = mpc.problems[i]
        exact = problem.solve_exact()
        t0 = time.perf_counter()
        de = problem.solve_de(**de_options)
        de_time.append(time.perf_counter() - t0)
        worse_violation = de.violation_m > exact.violation_m + VIOLATION_TIE_M
        same_band = not worse_violation
        de_worse_band += worse_violation
        if same_band:
            de_excess.append((de.cost - exact.cost) / max(abs(exact.cost), 1e-300))
        if same_band and de.cost <= exact.cost * (1 + 1e-9):
            de_optimal += 1
        agree &= bool(
            exact.violation_m <= de.violation_m + VIOLATION_TIE_M
            and (worse_violation or exact.cost <= de.cost * (1 + 1e-12))
        )
        seconds, measured, same = _enumeration(problem, measure_enumeration)
        enum_time.append(seconds)
        enum_measured.append(measured)
        agree &= same
    exact_time = times[steps]
    return {
        "sample_steps": steps,
        "de_time_median_s": float(np.median(de_time)),
        "de_over_exact_time_median": float(np.median(np.array(de_time) / exact_time)),
        "de_found_optimum": f"{de_optimal}/{len(steps)}",
        "de_worse_violation": f"{de_worse_band}/{len(steps)}",
        "de_relative_excess_median": float(np.median(de_excess)) if de_excess else None,
        "enumeration_time_median_s": float(np.median(enum_time)),
        "enumeration_measured": bool(all(enum_measured)),
        "enumeration_over_exact_time_median": float(np.median(np.array(enum_time) / exact_time)),
        "exact_never_worse": bool(agree),
    }


def _hydraulic_run(duration_s: float | None) -> dict:
    config = SimulationConfig.model_validate(
        {
            "controller": CASES["MPC2 delta=3mm"],
            "plant": {"kind": "hydraulic"},
            "duration_s": duration_s,
        }
    )
    simulate(config.model_copy(update={"duration_s": 0.5}))  # load compiled kernels
    result = simulate(config)
    m = result.metrics
    return {
        "status": result.status,
        "simulated_s": m.simulated_s,
        "wall_s": m.wall_time_s,
        "real_time_factor": m.real_time_factor,
        "e_rms_mm": m.e_rms_mm,
        "e_max_mm": m.e_max_mm,
        "p_used_kw": m.p_used_kw,
        "infeasible_steps": m.controller["infeasible_steps"],
        "prediction_error_rms_mm": m.controller["prediction_error_rms_m"] * MM_PER_M,
    }


def run_benchmark(quick: bool = False, progress=None) -> dict:
    """Run the benchmark; ``quick`` uses N in {5, 10}, 10 s runs, fewer samples."""
    horizons = (5, 10) if quick else (5, 10, 15, 20)
    duration = 10.0 if quick else None
    samples = 1 if quick else 4
    de_options = {"maxiter": 20 if quick else 60, "popsize": 15, "seed": 0}
    rows = []
    for n in horizons:
        for name, controller in CASES.items():
            if progress:
                progress(f"N={n} {name}")
            result, mpc = _closed_loop(controller, n, duration)
            times, nodes = mpc.solve_times_s, mpc.nodes_per_step
            quiet = mpc.retime()
            stats = result.metrics.controller
            row = {
                "case": name,
                "horizon_steps": n,
                "steps": int(len(times)),
                "status": result.status,
                "solve_median_s": float(np.median(times)),
                "solve_p99_s": float(np.percentile(times, 99)),
                "solve_max_s": float(times.max()),
                "retimed_median_s": float(np.median(quiet)),
                "retimed_p99_s": float(np.percentile(quiet, 99)),
                "retimed_max_s": float(quiet.max()),
                "step_median_s": result.metrics.controller_time_median_s,
                "nodes_median": float(np.median(nodes)),
                "nodes_max": int(nodes.max()),
                "all_steps_proven_optimal": stats["unproven_steps"] == 0,
                "infeasible_steps": stats["infeasible_steps"],
                "e_rms_mm": result.metrics.e_rms_mm,
                "p_used_kw": result.metrics.p_used_kw,
            }
            row |= _compare_on_samples(mpc, samples, de_options, measure_enumeration=not quick)
            rows.append(row)
    if progress:
        progress("hydraulic MPC2 run")
    hydraulic = _hydraulic_run(duration)
    report = {
        "quick": quick,
        "sample_time_s": 0.1,
        "de_options": de_options,
        "rows": rows,
        "hydraulic_mpc2": hydraulic,
        "targets": _check_targets(rows, hydraulic),
    }
    return report


def _check_targets(rows: list[dict], hydraulic: dict) -> list[dict]:
    checks = []
    for row in rows:
        limits = TARGETS.get(row["horizon_steps"])
        if limits is None:
            continue
        for stat, limit in zip(("median_s", "max_s"), limits, strict=False):
            for timing in ("solve", "retimed"):
                key = f"{timing}_{stat}"
                if limit is not None:
                    checks.append(
                        {
                            "what": f"N={row['horizon_steps']} {row['case']} {key}",
                            "value": row[key],
                            "limit": limit,
                            "met": row[key] <= limit,
                        }
                    )
        checks.append(
            {
                "what": f"N={row['horizon_steps']} {row['case']} every step exact",
                "value": row["all_steps_proven_optimal"],
                "limit": True,
                "met": row["all_steps_proven_optimal"],
            }
        )
    checks.append(
        {
            "what": "hydraulic MPC2 real-time factor",
            "value": hydraulic["real_time_factor"],
            "limit": 100.0,
            "met": hydraulic["real_time_factor"] >= 100.0,
        }
    )
    return checks


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:,.0f}"


def format_table(report: dict) -> str:
    """The report as Markdown tables."""
    lines = [
        "| N | case | in-loop median / p99 / max us | re-timed median / p99 / max us "
        "| nodes med/max | exact | DE/exact time | DE optimal | DE worse band "
        "| DE excess med | enum/exact time | e_rms mm | P_used kW |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        enum = f"{r['enumeration_over_exact_time_median']:.2g}"
        enum += "" if r["enumeration_measured"] else " (est.)"
        excess = r["de_relative_excess_median"]
        lines.append(
            f"| {r['horizon_steps']} | {r['case']} | {_us(r['solve_median_s'])} / "
            f"{_us(r['solve_p99_s'])} / {_us(r['solve_max_s'])} | "
            f"{_us(r['retimed_median_s'])} / {_us(r['retimed_p99_s'])} / "
            f"{_us(r['retimed_max_s'])} | {r['nodes_median']:.0f}/{r['nodes_max']} | "
            f"{'yes' if r['all_steps_proven_optimal'] else 'NO'} | "
            f"{r['de_over_exact_time_median']:.3g} | {r['de_found_optimum']} | "
            f"{r['de_worse_violation']} | {'-' if excess is None else f'{excess:.3g}'} | "
            f"{enum} | "
            f"{r['e_rms_mm']:.3f} | {r['p_used_kw']:.2f} |"
        )
    h = report["hydraulic_mpc2"]
    lines += [
        "",
        f"Hydraulic plant, MPC2 delta = 3 mm, N = 5: {h['status']}, "
        f"{h['simulated_s']:g} s simulated in {h['wall_s']:.3f} s = "
        f"{h['real_time_factor']:.0f}x real time, e_rms {h['e_rms_mm']:.3f} mm, "
        f"e_max {h['e_max_mm']:.2f} mm, {h['infeasible_steps']} infeasible steps, "
        f"prediction error rms {h['prediction_error_rms_mm']:.3f} mm",
        "",
        "| target | value | limit | met |",
        "|---|---|---|---|",
    ]
    for c in report["targets"]:
        value = c["value"]
        shown = (
            f"{value * 1e6:,.0f} us"
            if isinstance(value, float) and c["limit"] < 1
            else f"{value:.0f}x"
            if isinstance(value, float)
            else str(value)
        )
        limit = c["limit"]
        limit_shown = (
            f"{limit * 1e6:,.0f} us"
            if isinstance(limit, float) and limit < 1
            else f"{limit:g}x"
            if isinstance(limit, float)
            else str(limit)
        )
        lines.append(f"| {c['what']} | {shown} | {limit_shown} | {'yes' if c['met'] else 'NO'} |")
    return "\n".join(lines)


def default_out(quick: bool = False, cold: bool = False) -> Path:
    """``bench-out/solver[_cold][_quick].json`` (git-ignored)."""
    return Path("bench-out") / f"solver{'_cold' if cold else ''}{'_quick' if quick else ''}.json"


def run_and_write(out: Path | None = None, quick: bool = False, cold: bool = False) -> int:
    """``ddc bench``: run, print the table, write JSON at ``out`` and Markdown beside it.

    ``cold`` runs the real-time benchmark (:mod:`ddc_core.bench.realtime`) instead.
    The load average before and after goes into the JSON. Returns 0 when every target
    is met, else 1.
    """
    from .realtime import format_realtime_table, run_realtime_benchmark

    def say(message: str) -> None:
        print(message, flush=True)

    load_before = os.getloadavg()
    if cold:
        report = run_realtime_benchmark(quick=quick, progress=say)
        table = format_realtime_table(report)
    else:
        report = run_benchmark(quick=quick, progress=say)
        table = format_table(report)
    report["load_average"] = {"before": load_before, "after": os.getloadavg()}
    report |= {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
    }
    print(table)
    print(f"load average (1, 5, 15 min) before {load_before}, after {os.getloadavg()}")
    out = Path(out) if out is not None else default_out(quick, cold)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    out.with_suffix(".md").write_text(table + "\n")
    print(f"wrote {out} and {out.with_suffix('.md').name}")
    return 0 if all(c["met"] for c in report["targets"]) else 1
