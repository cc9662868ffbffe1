"""A study's report: the runs as CSV, percentiles, the paired comparison, plots, worst draws.

Everything is computed from the store (:class:`~ddc_core.study.store.StudyStore`), so a
report rewritten later, or from a resumed study, says the same. The headline sentence
is computed too: the energy ratio that 90 % of draws reach, the e_max difference that
90 % stay within, and the share of draws that meet both.
"""

from __future__ import annotations

import csv
import datetime
import json
import math
from pathlib import Path

import numpy as np

from .runner import RESULT_FIELDS
from .spec import StudySpec
from .store import StudyStore

__all__ = ["write_report", "study_table", "paired", "headline", "PERCENTILES"]

PERCENTILES = (5, 25, 50, 75, 95)
#: The share of draws the headline sentence speaks for.
HEADLINE_SHARE = 0.9
_COUNTS = ("ok", "stroke_exceeded", "unproven_steps", "infeasible_steps")
_METRICS = (
    ("p_used_kw", "P_used (kW)"),
    ("e_mse_mm2", "e_mse (mm^2)"),
    ("e_max_mm", "e_max (mm)"),
    ("band_violation_s", "time beyond the band (s)"),
)


def study_table(spec: StudySpec, store: StudyStore) -> dict[str, dict[str, np.ndarray]]:
    """``table[controller][field]``: one value per draw (NaN where a run is missing)."""
    table = {
        c: {f: np.full(spec.draws, np.nan) for f in (*RESULT_FIELDS, "ok")}
        for c in spec.controllers
    }
    for draw, controller, _, result in store.rows():
        row = table[controller]
        for f in RESULT_FIELDS:
            value = result[f]
            row[f][draw] = float(value == "completed") if f == "status" else float(value)
        row["ok"][draw] = float(result["status"] == "completed")
    return table


def paired(spec: StudySpec, table: dict, controller: str) -> dict[str, np.ndarray]:
    """Per draw: the baseline's P_used over ``controller``'s, and the error differences."""
    base, other = table[spec.baseline], table[controller]
    return {
        "energy_ratio": base["p_used_kw"] / other["p_used_kw"],
        "e_max_diff_mm": other["e_max_mm"] - base["e_max_mm"],
        "e_mse_diff_mm2": other["e_mse_mm2"] - base["e_mse_mm2"],
    }


def headline(spec: StudySpec, table: dict, controller: str) -> dict:
    """The sentence's numbers for ``controller`` against the baseline, from the data.

    Y: the energy ratio that ``HEADLINE_SHARE`` of the draws reach (rounded down to 0.1);
    Z: the e_max difference that share stays within (rounded up to 0.1 mm); X: the share
    of draws with both ratio >= Y and difference <= Z (only completed runs count).
    """
    pair = paired(spec, table, controller)
    ok = (table[spec.baseline]["ok"] == 1) & (table[controller]["ok"] == 1)
    ratio, diff = pair["energy_ratio"][ok], pair["e_max_diff_mm"][ok]
    if ratio.size == 0:
        return {"draws": 0}
    y = math.floor(float(np.quantile(ratio, 1 - HEADLINE_SHARE)) * 10) / 10
    z = math.ceil(float(np.quantile(diff, HEADLINE_SHARE)) * 10) / 10
    share = float(np.mean((ratio >= y) & (diff <= z)))
    draws = int(np.count_nonzero(~np.isnan(table[controller]["p_used_kw"])))
    return {"draws": draws, "completed": int(ratio.size), "x": share, "y": y, "z_mm": z}


def _sentence(spec: StudySpec, controller: str, h: dict) -> str:
    if not h["draws"]:
        return f"No draw of {controller} completed."
    x, y, z = 100 * h["x"], h["y"], h["z_mm"]
    within = f"an e_max at most {z:+.1f} mm from {spec.baseline}'s"
    if y > 1.0:
        return (
            f"In {x:.0f} % of the {h['completed']} completed draws, {controller} used at least "
            f"{y:.1f}x less energy than {spec.baseline}, with {within}."
        )
    return (
        f"No: in {HEADLINE_SHARE:.0%} of the draws {controller} did not reach a ratio above "
        f"1 (ratio {y:.1f}x or more in {x:.0f} % of the draws, with {within})."
    )


def _percentile_rows(values: np.ndarray) -> list[str]:
    finite = values[np.isfinite(values)]
    if not finite.size:
        return ["-"] * len(PERCENTILES)
    return [f"{v:.3g}" for v in np.percentile(finite, PERCENTILES)]


def _write_csv(spec: StudySpec, store: StudyStore, path: Path) -> None:
    params = list(spec.parameters)
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["draw", "controller", "noise_seed", *params, *RESULT_FIELDS])
        for draw, controller, _, result in store.rows():
            values = spec.values(draw)
            writer.writerow(
                [draw, controller, spec.noise_seed(draw)]
                + [repr(values[p]) for p in params]
                + [result[f] for f in RESULT_FIELDS]
            )


def _plot(spec: StudySpec, table: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    fig, axes = plt.subplots(1, len(_METRICS), figsize=(4 * len(_METRICS), 3.4))
    for ax, (field, label) in zip(axes, _METRICS, strict=True):
        for controller, row in table.items():
            values = row[field][np.isfinite(row[field])]
            ax.hist(values, bins=30, histtype="step", label=controller)
        ax.set_xlabel(label)
        ax.set_ylabel("draws")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "distributions.png", dpi=110)
    plt.close(fig)
    names.append("distributions.png")
    others = [c for c in spec.controllers if c != spec.baseline]
    params = list(spec.parameters)
    if params and others:
        values = {p: np.array([spec.values(d)[p] for d in range(spec.draws)]) for p in params}
        fig, axes = plt.subplots(
            2, len(params), figsize=(3.4 * len(params), 6.2), squeeze=False, sharey="row"
        )
        for j, p in enumerate(params):
            for c in others:
                pair = paired(spec, table, c)
                axes[0, j].scatter(values[p], pair["energy_ratio"], s=6, label=c)
                axes[1, j].scatter(values[p], pair["e_max_diff_mm"], s=6, label=c)
            axes[1, j].set_xlabel(p)
        axes[0, 0].set_ylabel(f"P_used {spec.baseline} / P_used")
        axes[1, 0].set_ylabel(f"e_max - e_max {spec.baseline} (mm)")
        axes[0, 0].legend()
        fig.tight_layout()
        fig.savefig(out / "ratio_vs_parameters.png", dpi=110)
        plt.close(fig)
        names.append("ratio_vs_parameters.png")
    return names


def _worst(spec: StudySpec, table: dict, out: Path) -> list[tuple[str, str, int, str]]:
    """Per non-baseline controller, the draws of least energy ratio and largest e_max,
    saved as the configs of every controller of that draw (each reruns exactly)."""
    folder = out / "worst"
    folder.mkdir(exist_ok=True)
    saved = []
    for c in spec.controllers:
        if c == spec.baseline:
            continue
        pair = paired(spec, table, c)
        picks = []
        if np.isfinite(pair["energy_ratio"]).any():
            picks.append(("least energy ratio", int(np.nanargmin(pair["energy_ratio"]))))
        if np.isfinite(table[c]["e_max_mm"]).any():
            picks.append(("largest e_max", int(np.nanargmax(table[c]["e_max_mm"]))))
        for why, draw in picks:
            names = [
                f"draw{draw:05d}-{label.replace('+', '')}.json" for label in (c, spec.baseline)
            ]
            for label, name in zip((c, spec.baseline), names, strict=True):
                config = spec.config(draw, label).model_dump(mode="json")
                (folder / name).write_text(json.dumps(config, indent=2) + "\n")
            saved.append((c, why, draw, names[0]))
    return saved


def nominal_runs(spec: StudySpec) -> dict[str, dict]:
    """Each controller on ``base`` with the exact model and an ideal sensor: the reference
    the draws are read against (the paper's setting)."""
    from ..config import SensorConfig
    from .runner import run_study_point

    exact = spec.base.model_copy(update={"truth": None, "sensor": SensorConfig(), "fault": None})
    return {
        label: run_study_point(
            exact.model_copy(update={"controller": ctrl}).model_dump_json(), spec.band_m
        )
        for label, ctrl in spec.controllers.items()
    }


def write_report(spec: StudySpec, out_dir: Path) -> Path:
    """Write ``runs.csv``, the plots, ``worst/`` and ``report.md`` into ``out_dir``."""
    store = StudyStore(out_dir, spec)
    try:
        table = study_table(spec, store)
        _write_csv(spec, store, out_dir / "runs.csv")
        sessions = store.sessions()
        stored = len(store.rows())
    finally:
        store.close()
    plots = _plot(spec, table, out_dir)
    worst = _worst(spec, table, out_dir)
    lines = _report_lines(spec, table, sessions, stored, plots, worst, nominal_runs(spec))
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _report_lines(spec, table, sessions, stored, plots, worst, nominal) -> list[str]:
    others = [c for c in spec.controllers if c != spec.baseline]
    lines = [f"# Study `{spec.name}`: {spec.draws} draws x {len(spec.controllers)} controllers", ""]
    lines += [
        "Each draw runs every controller on the same plant truth and the same sensor noise "
        f"sequence (seed {spec.seed}); the controllers keep the nominal model. "
        f"{stored} of {spec.run_count} runs are stored.",
        "",
    ]
    lines += [f"**{_sentence(spec, c, headline(spec, table, c))}**" for c in others] + [""]
    lines += [
        "## Reference: the exact model and an ideal sensor",
        "",
        "The base run without truth, sensor or fault (the paper's setting):",
        "",
        "| controller | P_used (kW) | e_mse (mm^2) | e_max (mm) | "
        f"{spec.baseline} P_used / P_used |",
        "|---|---|---|---|---|",
    ]
    base_kw = nominal[spec.baseline]["p_used_kw"]
    for label, row in nominal.items():
        lines.append(
            f"| {label} | {row['p_used_kw']:.3g} | {row['e_mse_mm2']:.3g} | "
            f"{row['e_max_mm']:.3g} | {base_kw / row['p_used_kw']:.2f} |"
        )
    lines += ["", "## Varied fields", "", "| field | distribution |", "|---|---|"]
    for path, dist in spec.parameters.items():
        lines.append(f"| `{path}` | {json.dumps(dist.model_dump())} |")
    lines += ["", f"Base run: `{spec.base.model_dump_json(exclude_none=True)}`", ""]
    lines += ["## Controllers", ""]
    for label, ctrl in spec.controllers.items():
        lines.append(f"- {label}: `{ctrl.model_dump_json()}`")
    lines += ["", "## Per controller (percentiles over the draws)", ""]
    head = " | ".join(f"p{p}" for p in PERCENTILES)
    for field, label in _METRICS:
        lines += [f"### {label}", "", f"| controller | {head} |", "|---" * 6 + "|"]
        for c, row in table.items():
            lines.append(f"| {c} | " + " | ".join(_percentile_rows(row[field])) + " |")
        lines.append("")
    lines += ["| controller | completed | stroke exceeded | unproven steps | infeasible steps |"]
    lines += ["|---|---|---|---|---|"]
    for c, row in table.items():
        counts = [int(np.nansum(row[f])) for f in _COUNTS]
        lines.append(f"| {c} | " + " | ".join(map(str, counts)) + " |")
    lines += ["", f"## Paired against {spec.baseline} (percentiles over the draws)", ""]
    lines += [f"| controller | quantity | {head} |", "|---" * 7 + "|"]
    for c in others:
        for key, value in paired(spec, table, c).items():
            lines.append(f"| {c} | {key} | " + " | ".join(_percentile_rows(value)) + " |")
    lines.append("")
    base = table[spec.baseline]
    for c in others:
        row = table[c]
        both = (row["p_used_kw"] < base["p_used_kw"]) & (row["e_mse_mm2"] <= base["e_mse_mm2"])
        both_max = (row["p_used_kw"] < base["p_used_kw"]) & (row["e_max_mm"] <= base["e_max_mm"])
        lines.append(
            f"- {c} better on both (less energy and no larger e_mse): "
            f"{100 * np.mean(both):.0f} % of draws; with e_max instead of e_mse: "
            f"{100 * np.mean(both_max):.0f} %."
        )
    lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    lines += ["## Worst draws (configs that rerun exactly: `ddc simulate --config FILE`)", ""]
    for c, why, draw, name in worst:
        lines.append(f"- {c}, {why}: draw {draw}, `worst/{name}` (and its {spec.baseline} twin)")
    lines += ["", "## Wall time", ""]
    for s in sessions:
        start = datetime.datetime.fromtimestamp(s["started_unix"], datetime.UTC)
        wall = (s["ended_unix"] or s["started_unix"]) - s["started_unix"]
        load = json.loads(s["load_average"] or "null")
        lines.append(
            f"- {s['ran']} runs in {wall:.0f} s ({s['ran'] / max(wall, 1e-9):.2f} runs/s) on "
            f"{s['executor']}, started {start:%Y-%m-%d %H:%M} UTC; load average at the end "
            f"(1, 5, 15 min): {', '.join(f'{v:.1f}' for v in load) if load else '?'}"
        )
    per_run = [np.nanmedian(row["wall_time_s"]) for row in table.values()]
    lines += [
        "",
        "Median wall time of one run: "
        + ", ".join(f"{c} {v:.2f} s" for c, v in zip(table, per_run, strict=True))
        + ".",
        "",
        "Rerun: `ddc study FILE --out FOLDER` (resumes a stopped study; the CSV is `runs.csv`).",
    ]
    return lines
