"""``ddc reproduce``: run every study on a process pool and write the report."""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from ..calibrate import calibrate, leave_one_group_out
from ..config import (
    CONTROLLER_LABELS,
    DEFAULT_TAU_F_S,
    PidFsaConfig,
    SystemConfig,
)
from ..metrics import HEADLINE_METRICS
from ..sweeps import apply_overrides, local_executor, run_many, run_point
from ..tuning import tune_for_error
from .baseline import baseline_models, period_configs
from .claims import TUNED_TOLERANCE, Claim, judge_claims
from .control_figures import write_control_figures
from .de_compare import DE_LADDER, PER_STRATUM, de_ladder
from .figures import plot_pareto, plot_study_pair
from .paper_data import TABLE3
from .report import write_report
from .studies import (
    base_config,
    calibrated_fields,
    studies,
    table3_configs,
    table3_targets,
    tuning_plan,
)

__all__ = ["reproduce", "Reproduction", "TARGET_E_MSE_MM2"]

# The paper tunes its Fig. 9 controllers to "maximum 3 mm mean squared error".
TARGET_E_MSE_MM2 = 3.0
ROW_FIELDS = [
    *HEADLINE_METRICS,
    "valve_switchings",
    "controller_time_median_s",
    "controller_time_max_s",
]
ENERGY_FIELDS = ["drawn_kj", "net_kj", "valve_loss_kj", "residual_kj"]
QUICK_LADDER = [(10, 5), (60, 15), (300, 40)]
CALIBRATION_EVALUATIONS = 60  # Nelder-Mead on three fields converges in about 40-60
FOLD_EVALUATIONS = 24  # each leave-one-family-out fit starts from the full fit


@dataclass
class Reproduction:
    """What a reproduction produced: rows per study, Table 3 (default and calibrated),
    tuned rows, DE ladder, Fig. 3-4 data, claims, timing."""

    out_dir: Path
    quick: bool
    elapsed_s: float
    study_rows: dict[str, list[dict]]
    table3_rows: list[dict]
    calibrated_rows: list[dict]
    calibration: dict
    tuned: dict[str, dict]
    de_ladder: list[dict]
    control: dict
    claims: list[Claim]
    baseline: dict


def _row(summary: dict, **extra) -> dict:
    metrics = summary["metrics"]
    row = {**extra, "status": summary["status"]}
    row.update({k: metrics[k] for k in ROW_FIELDS})
    row.update({k: metrics["energy"][k] for k in ENERGY_FIELDS})
    stats = metrics.get("controller", {})
    for key in ("infeasible_steps", "proven_optimal_share", "worst_gap"):
        row[key] = stats.get(key)
    return row


def _table3_rows(summaries: list[dict]) -> list[dict]:
    rows = []
    for ref, summary in zip(TABLE3, summaries, strict=True):
        kind, w1, w4, delta_mm, p_kw, mse, e_max, shifts, starred = ref
        rows.append(
            _row(
                summary,
                controller=kind,
                w1=w1,
                w4=w4,
                delta_mm=delta_mm,
                starred=starred,
                paper_p_used_kw=p_kw,
                paper_e_mse_mm2=mse,
                paper_e_max_mm=e_max,
                paper_n_shift=shifts,
            )
        )
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


class _Progress:
    """Counts finished runs against an estimated total for ``progress(done, total)``;
    reports 0 done at once, since the first runs take a while to finish."""

    def __init__(self, total: int, progress: Callable[[int, int], None] | None):
        self.done, self.total, self.progress = 0, total, progress
        self.tick(0)

    def tick(self, count: int = 1) -> None:
        self.done += count
        if self.progress is not None:
            self.progress(min(self.done, self.total), self.total)


def _tune(pool: Executor, quick: bool, ticks: _Progress) -> dict[str, dict]:
    """Each controller's least-energy setting meeting the target, three at once."""

    def evaluate(config):
        summary = pool.submit(run_point, config.model_dump_json()).result()
        ticks.tick()
        return summary

    refinements = 2 if quick else 4
    with ThreadPoolExecutor(3) as threads:
        jobs = {
            kind: threads.submit(
                tune_for_error,
                base_config({"kind": kind}, "hydraulic", quick),
                path,
                TARGET_E_MSE_MM2,
                grid,
                evaluate,
                refinements,
                log_scale,
                TUNED_TOLERANCE,
            )
            for kind, path, grid, log_scale in tuning_plan(quick)
        }
        tunings = {kind: job.result() for kind, job in jobs.items()}
    return {
        kind: _row(
            t.summary,
            controller=kind,
            parameter=t.path,
            value=t.value,
            met=t.met,
            history=t.history,
        )
        for kind, t in tunings.items()
    }


def _calibrate(pool: Executor, quick: bool, ticks: _Progress) -> tuple[dict, list[dict]]:
    """Fit the assumed system fields to Table 3; the fit and the calibrated rows."""

    def evaluate_many(configs):
        summaries = run_many(configs, pool)
        ticks.tick(len(configs))
        return summaries

    base = base_config({"kind": "pid"}, "hydraulic", quick)
    fields, targets = calibrated_fields(), table3_targets()
    budget, fold_budget = (3, 2) if quick else (CALIBRATION_EVALUATIONS, FOLD_EVALUATIONS)
    result = calibrate(base, fields, targets, evaluate_many, max_evaluations=budget)
    folds = leave_one_group_out(
        base,
        fields,
        targets,
        lambda t: t.overrides["controller.kind"],
        evaluate_many,
        fold_budget,
        start_values=result.values,
    )
    fig8 = next(s for s in studies(quick) if s.key == "fig8")
    fig8_configs = [apply_overrides(c, result.values) for c in fig8.configs]
    periods = period_configs(quick, result.values)
    summaries = run_many(table3_configs(quick, result.values) + fig8_configs + periods, pool)
    ticks.tick(len(periods))
    fig8_end = 9 + len(fig8_configs)
    calibration = asdict(result) | {
        "fig8": [
            _row(summary, value=v)
            for v, summary in zip(fig8.values, summaries[9:fig8_end], strict=True)
        ],
        "period_rows": _period_rows(periods, summaries[fig8_end:]),
        "folds": folds,
    }
    return calibration, _table3_rows(summaries[:9])


def _period_rows(configs, summaries) -> list[dict]:
    return [
        _row(s, fsa_period_s=c.controller.fsa_period_s, w4=c.controller.w4)
        for c, s in zip(configs, summaries, strict=True)
    ]


def reproduce(
    out_dir: str | Path,
    quick: bool = False,
    workers: int | None = None,
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Reproduction:
    """Run Fig. 3-8, Table 3 (default and calibrated), its re-tuning and the DE ladder;
    judge the claims; write ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Gets ``report.md``, PNG figures and ``data/`` (CSV per study, ``results.json``).
    quick : bool
        A smoke test: small grids on an 8 s trajectory; its verdicts are indicative only.
    workers : int, optional
        Size of the local process pool (default: one per core).
    executor : Executor, optional
        Any ``concurrent.futures``-style executor instead of the local pool.
    progress : callable, optional
        ``progress(done, total)`` as runs finish (the total is an estimate).
    """
    start = time.perf_counter()
    out = Path(out_dir)
    (out / "data").mkdir(parents=True, exist_ok=True)
    all_studies = studies(quick)
    periods = period_configs(quick)
    configs = [c for s in all_studies for c in s.configs] + table3_configs(quick) + periods
    calibration_evals = 3 + 3 * 2 if quick else CALIBRATION_EVALUATIONS + 2 * FOLD_EVALUATIONS
    ticks = _Progress(
        len(configs) + len(periods) + 3 * (10 if quick else 18) + 9 * (calibration_evals + 1),
        progress,
    )
    ladder = QUICK_LADDER if quick else DE_LADDER
    de_configs = [
        base_config({"kind": "mpc1", "w1": 1e-5}, "hydraulic", quick),
        base_config({"kind": "mpc2", "delta_m": 3e-3}, "hydraulic", quick),
    ]
    pool = executor or local_executor(workers)
    try:
        de_jobs = [
            pool.submit(de_ladder, c, 2 if quick else PER_STRATUM, ladder) for c in de_configs
        ]
        summaries = run_many(configs, pool, progress=lambda *_: ticks.tick())
        tuned = _tune(pool, quick, ticks)
        calibration, calibrated_rows = _calibrate(pool, quick, ticks)
        ladders = [job.result() for job in de_jobs]
    finally:
        if executor is None:
            pool.shutdown()
    control = write_control_figures(out, SystemConfig(), PidFsaConfig(), DEFAULT_TAU_F_S)
    study_rows, k = {}, 0
    for study in all_studies:
        study_rows[study.key] = [
            _row(summaries[k + i], value=v) for i, v in enumerate(study.values)
        ]
        k += len(study.values)
    table3_rows = _table3_rows(summaries[k : k + 9])
    baseline = baseline_models(
        _period_rows(periods, summaries[k + 9 :]),
        calibration,
        tuned,
        calibrated_rows,
        TARGET_E_MSE_MM2,
    )
    claims = judge_claims(study_rows, tuned, TARGET_E_MSE_MM2, indicative=quick)
    _write_outputs(
        out,
        all_studies,
        study_rows,
        table3_rows,
        calibrated_rows,
        calibration["fig8"],
        tuned,
        ladders,
    )
    elapsed = time.perf_counter() - start
    result = Reproduction(
        out,
        quick,
        elapsed,
        study_rows,
        table3_rows,
        calibrated_rows,
        calibration,
        tuned,
        ladders,
        control,
        claims,
        baseline,
    )
    (out / "data" / "results.json").write_text(
        json.dumps(
            {
                "quick": quick,
                "elapsed_s": elapsed,
                "target_e_mse_mm2": TARGET_E_MSE_MM2,
                "studies": study_rows,
                "table3": table3_rows,
                "table3_calibrated": calibrated_rows,
                "calibration": calibration,
                "tuned": tuned,
                "de_ladder": ladders,
                "control": control,
                "claims": [asdict(c) for c in claims],
                "baseline": baseline,
                "notes": {s.key: s.notes for s in all_studies},
            },
            indent=1,
        )
    )
    _write_csv(
        out / "data" / "fsa_period.csv",
        [
            {"model": name, **row}
            for name, study in baseline.items()
            for period in study["periods"]
            for row in period["runs"]
        ],
    )
    _write_csv(
        out / "data" / "fsa_period_margins.csv",
        [
            {"model": name, "fsa_period_s": p["fsa_period_s"], **p["margins"]}
            | {"respects_settling": p["respects_settling"], **study["shift"]}
            for name, study in baseline.items()
            for p in study["periods"]
        ],
    )
    write_report(result, all_studies, TARGET_E_MSE_MM2)
    return result


def _write_outputs(
    out: Path,
    all_studies,
    study_rows,
    table3_rows,
    calibrated_rows,
    calibration_fig8,
    tuned,
    ladders,
) -> None:
    """CSV of every table and the PNG figures of Fig. 6-8 and the Pareto fronts."""
    data = out / "data"
    for key, rows in study_rows.items():
        _write_csv(data / f"{key}.csv", rows)
    _write_csv(data / "table3.csv", table3_rows)
    _write_csv(data / "table3_calibrated.csv", calibrated_rows)
    _write_csv(data / "fig8_calibrated.csv", calibration_fig8)
    _write_csv(
        data / "tuned.csv",
        [{k: v for k, v in row.items() if k != "history"} for row in tuned.values()],
    )
    _write_csv(
        data / "tuning_history.csv",
        [
            {"controller": kind, "value": v, "e_mse_mm2": e, "p_used_kw": p, "n_shift": n}
            for kind, row in tuned.items()
            for v, e, p, n in row["history"]
        ],
    )
    _write_csv(
        data / "de_ladder.csv",
        [
            {
                "controller": lad["controller"],
                **{k: v for k, v in rung.items() if k != "problem_ids"},
            }
            | {"problem_ids": " ".join(map(str, rung["problem_ids"]))}
            for lad in ladders
            for rung in lad["rungs"]
        ],
    )
    by_key = {s.key: s for s in all_studies}
    plot_study_pair([by_key["fig6a"], by_key["fig6b"]], study_rows, out / "fig6.png")
    plot_study_pair([by_key["fig7a"], by_key["fig7b"]], study_rows, out / "fig7.png")
    plot_study_pair([by_key["fig8"]], study_rows, out / "fig8.png")
    hydraulic = {
        "MPC1": study_rows["fig7a"],
        "MPC2": study_rows["fig7b"],
        "PID+FSA": study_rows["fig8"],
    }
    for row in table3_rows + list(tuned.values()):
        label = CONTROLLER_LABELS[row["controller"]]
        hydraulic[label] = hydraulic[label] + [row]
    plot_pareto(hydraulic, out / "pareto.png")
