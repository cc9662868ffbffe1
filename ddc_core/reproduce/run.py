"""``ddc reproduce``: run every study on a process pool and write the report."""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from ..config import CONTROLLER_LABELS
from ..metrics import HEADLINE_METRICS
from ..sweeps import local_executor, run_many, run_point
from ..tuning import tune_for_error
from .claims import Claim, judge_claims
from .de_compare import compare_de_on_run
from .figures import plot_pareto, plot_study_pair
from .paper_data import TABLE3
from .report import write_report
from .studies import TUNING, base_config, studies, table3_configs

__all__ = ["reproduce", "Reproduction", "TARGET_E_MSE_MM2"]

# The paper tunes its Fig. 9 controllers to "maximum 3 mm mean squared error".
TARGET_E_MSE_MM2 = 3.0
ROW_FIELDS = [*HEADLINE_METRICS, "valve_switchings", "controller_time_median_s",
              "controller_time_max_s"]


@dataclass
class Reproduction:
    """What a reproduction produced: rows per study, Table 3, tuned rows, claims, timing."""

    out_dir: Path
    quick: bool
    elapsed_s: float
    study_rows: dict[str, list[dict]]
    table3_rows: list[dict]
    tuned: dict[str, dict]
    de_comparison: list[dict]
    claims: list[Claim]


def _row(summary: dict, **extra) -> dict:
    metrics = summary["metrics"]
    row = {**extra, "status": summary["status"]}
    row.update({k: metrics[k] for k in ROW_FIELDS})
    row["infeasible_steps"] = metrics.get("controller", {}).get("infeasible_steps")
    return row


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def reproduce(out_dir: str | Path, quick: bool = False, workers: int | None = None,
              executor: Executor | None = None,
              progress: Callable[[int, int], None] | None = None) -> Reproduction:
    """Run Fig. 6-8, Table 3 and its re-tuning, judge the claims, write ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Gets ``report.md``, PNG figures and ``data/`` (CSV per study, ``results.json``).
    quick : bool
        A small grid on an 8 s trajectory (for tests and a first look).
    workers : int, optional
        Size of the local process pool (default: one per core).
    executor : Executor, optional
        Any ``concurrent.futures``-style executor instead of the local pool.
    progress : callable, optional
        ``progress(done, total)`` as runs finish.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    (out / "data").mkdir(parents=True, exist_ok=True)
    all_studies = studies(quick)
    configs = [c for s in all_studies for c in s.configs] + table3_configs(quick)
    iterations = 4 if quick else 9
    total = len(configs) + len(TUNING) * (iterations + 1)
    done = [0]

    def tick(*_):
        done[0] += 1
        if progress is not None:
            progress(min(done[0], total), total)

    de_configs = [base_config({"kind": "mpc1", "w1": 1e-5}, "hydraulic", quick),
                  base_config({"kind": "mpc2", "delta_m": 3e-3}, "hydraulic", quick)]
    pool = executor or local_executor(workers)
    try:
        de_jobs = [pool.submit(compare_de_on_run, c, 20 if quick else 10) for c in de_configs]
        summaries = run_many(configs, pool, progress=tick)

        def evaluate(config):
            summary = pool.submit(run_point, config.model_dump_json()).result()
            tick()
            return summary

        with ThreadPoolExecutor(len(TUNING)) as threads:
            jobs = {kind: threads.submit(tune_for_error, base_config({"kind": kind}, "hydraulic",
                                                                     quick),
                                         path, TARGET_E_MSE_MM2, low, high, evaluate,
                                         iterations, log_scale)
                    for kind, path, low, high, log_scale in TUNING}
            tunings = {kind: job.result() for kind, job in jobs.items()}
        de_comparison = [job.result() for job in de_jobs]
    finally:
        if executor is None:
            pool.shutdown()
    study_rows, k = {}, 0
    for study in all_studies:
        study_rows[study.key] = [_row(summaries[k + i], value=v)
                                 for i, v in enumerate(study.values)]
        k += len(study.values)
    table3_rows = []
    for ref, summary in zip(TABLE3, summaries[k:], strict=False):
        kind, w1, w4, delta_mm, p_kw, mse, e_max, shifts, starred = ref
        table3_rows.append(_row(summary, controller=kind, w1=w1, w4=w4, delta_mm=delta_mm,
                                starred=starred, paper_p_used_kw=p_kw, paper_e_mse_mm2=mse,
                                paper_e_max_mm=e_max, paper_n_shift=shifts))
    tuned = {kind: _row(t.summary, controller=kind, parameter=t.path, value=t.value,
                        history=t.history) for kind, t in tunings.items()}
    claims = judge_claims(study_rows, tuned)
    for key, rows in study_rows.items():
        _write_csv(out / "data" / f"{key}.csv", rows)
    _write_csv(out / "data" / "table3.csv", table3_rows)
    _write_csv(out / "data" / "tuned.csv", [{k: v for k, v in row.items() if k != "history"}
                                            for row in tuned.values()])
    by_key = {s.key: s for s in all_studies}
    plot_study_pair([by_key["fig6a"], by_key["fig6b"]], study_rows, out / "fig6.png")
    plot_study_pair([by_key["fig7a"], by_key["fig7b"]], study_rows, out / "fig7.png")
    plot_study_pair([by_key["fig8"]], study_rows, out / "fig8.png")
    hydraulic = {"MPC1": study_rows["fig7a"], "MPC2": study_rows["fig7b"],
                 "PID+FSA": study_rows["fig8"]}
    for row in table3_rows + list(tuned.values()):
        label = CONTROLLER_LABELS[row["controller"]]
        hydraulic[label] = hydraulic[label] + [row]
    plot_pareto(hydraulic, out / "pareto.png")
    elapsed = time.perf_counter() - start
    result = Reproduction(out, quick, elapsed, study_rows, table3_rows, tuned, de_comparison,
                          claims)
    (out / "data" / "results.json").write_text(json.dumps({
        "quick": quick, "elapsed_s": elapsed, "target_e_mse_mm2": TARGET_E_MSE_MM2,
        "studies": study_rows, "table3": table3_rows, "tuned": tuned,
        "de_comparison": de_comparison,
        "claims": [asdict(c) for c in claims],
        "notes": {s.key: s.notes for s in all_studies}}, indent=1))
    write_report(result, all_studies, TARGET_E_MSE_MM2)
    return result
