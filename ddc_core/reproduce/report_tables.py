"""Markdown tables of the report: Table 3 (default and calibrated), claim 6's fronts, DE
ladder."""

from __future__ import annotations

from ..config import CONTROLLER_LABELS
from ..units import MS_PER_S
from .fronts import FrontReading, Run

__all__ = [
    "NAMES",
    "setting",
    "table3_lines",
    "calibration_lines",
    "front_lines",
    "ladder_lines",
    "residual_lines",
    "ratio",
]

NAMES = CONTROLLER_LABELS  # the core's labels, by controller kind
TIED_CORRELATION = 0.9  # fitted fields correlated this much act only together


def setting(row: dict) -> str:
    """The row's one parameter, as the paper writes it."""
    if row["controller"] == "mpc1":
        return f"W1 = {row['w1']:g}"
    if row["controller"] == "mpc2":
        return f"delta = {row['delta_mm']:g} mm"
    return f"W4 = {row['w4']:g}"


def ratio(a: float, b: float) -> str:
    """``a / b`` to two decimals, n/a for a zero ``b``."""
    return f"{a / b:.2f}" if b else "n/a"


OFF_SHARE = 0.2  # a Table 3 cell more than this far from the paper's is marked


def _cell(ours: float, paper: float, fmt: str) -> str:
    text = f"{ours:{fmt}} / {paper:{fmt}} ({ratio(ours, paper)})"
    off = not paper or abs(ours / paper - 1) > OFF_SHARE
    return f"**{text}**" if off else text


def table3_lines(default: list[dict], calibrated: list[dict]) -> list[str]:
    """Table 3 on the default and on the calibrated model, each cell ours / paper."""
    lines = [
        "| controller | setting | P_used kW, default | P_used kW, calibrated | "
        "N_shift, default | N_shift, calibrated | e_mse mm^2, default | e_mse mm^2, calibrated "
        "| e_max mm, default | e_max mm, calibrated | energy / PID*, default (paper) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    pid_star = next(r for r in default if r["controller"] == "pid" and r["starred"])
    for r, c in zip(default, calibrated, strict=True):
        star = "*" if r["starred"] else ""
        lines.append(
            f"| {NAMES[r['controller']]}{star} | {setting(r)} | "
            f"{_cell(r['p_used_kw'], r['paper_p_used_kw'], '.2f')} | "
            f"{_cell(c['p_used_kw'], c['paper_p_used_kw'], '.2f')} | "
            f"{_cell(r['n_shift'], r['paper_n_shift'], 'd')} | "
            f"{_cell(c['n_shift'], c['paper_n_shift'], 'd')} | "
            f"{_cell(r['e_mse_mm2'], r['paper_e_mse_mm2'], '.2f')} | "
            f"{_cell(c['e_mse_mm2'], c['paper_e_mse_mm2'], '.2f')} | "
            f"{_cell(r['e_max_mm'], r['paper_e_max_mm'], '.1f')} | "
            f"{_cell(c['e_max_mm'], c['paper_e_max_mm'], '.1f')} | "
            f"{ratio(r['p_used_kw'], pid_star['p_used_kw'])} "
            f"({ratio(r['paper_p_used_kw'], pid_star['paper_p_used_kw'])}) |"
        )
    return lines


def calibration_lines(calibration: dict, bounds: dict[str, tuple[float, float]]) -> list[str]:
    """The fitted fields against their defaults and bounds, the fit's cost and status,
    the fields the data cannot tell apart, and the leave-one-family-out validation."""
    paths = list(calibration["values"])
    lines = ["| field | default | calibrated | bounds |", "|---|---|---|---|"]
    for path, value in calibration["values"].items():
        low, high = bounds[path]
        edge = " (at a bound)" if min(value / low, high / value) < 1.01 else ""
        lines.append(
            f"| `{path}` | {calibration['start'][path]:.4g} | {value:.4g}{edge} | "
            f"{low:.3g} .. {high:.3g} |"
        )
    weights = ", ".join(f"{k} {w:g}" for k, w in calibration["weights"].items())
    lines += [
        "",
        f"Log least squares over P_used, N_shift, e_mse and e_max of the nine rows "
        f"(weights: {weights}): cost (half the sum of weighted squared log residuals) "
        f"{calibration['cost_start']:.3f} with the defaults, {calibration['cost']:.3f} "
        f"calibrated ({calibration['cost'] / 9:.3f} a row), after "
        f"{calibration['evaluations']} evaluations ({calibration['runs']} runs); "
        f"**{calibration['message'].rstrip('.')}**.",
    ]
    corr = calibration["correlation"]
    pairs = [
        (paths[i], paths[j], corr[i][j])
        for i in range(len(paths))
        for j in range(i + 1, len(paths))
        if corr and abs(corr[i][j]) >= TIED_CORRELATION
    ]
    lines += [
        "",
        "Correlation of the fitted fields (Jacobian at the fit): "
        + ", ".join(
            f"`{paths[i]}` / `{paths[j]}` {corr[i][j]:+.2f}"
            for i in range(len(paths))
            for j in range(i + 1, len(paths))
        )
        + ". "
        + (
            "The data cannot tell apart "
            + "; ".join(f"`{a}` and `{b}` ({c:+.2f})" for a, b, c in pairs)
            + ": they act almost only together (dead volume and bulk modulus as V / beta)."
            if pairs
            else f"No pair reaches |{TIED_CORRELATION:g}| at this fit."
        ),
    ]
    folds = calibration.get("folds", [])
    if folds:
        lines += [
            "",
            "Leave one family out: fit on the other two families (starting from the fit "
            "above), predict the one left out. Cost a row (half its weighted squared log "
            "residuals), held out against in-sample:",
            "",
            "| left out | " + " | ".join(f"`{p.split('.')[-1]}`" for p in paths) + " | converged "
            "| in-sample cost a row | held-out cost a row | held-out rows, ours / paper |",
            "|---|" + "---|" * len(paths) + "---|---|---|---|",
        ]
        for f in folds:
            rows = "; ".join(
                ", ".join(f"{k} {r['fitted'][k]:.3g}/{v:.3g}" for k, v in r["target"].items())
                for r in f["held_out_rows"]
            )
            lines.append(
                f"| {NAMES[f['left_out']]} | "
                + " | ".join(f"{f['values'][p]:.3g}" for p in paths)
                + f" | {'yes' if f['converged'] else 'no'} | "
                f"{f['in_sample_cost_per_row']:.3f} | {f['held_out_cost_per_row']:.3f} | {rows} |"
            )
    return lines


def _run_cell(run: Run | None) -> str:
    if run is None:
        return "none"
    return f"{run.p_used_kw:.3g} kW at {run.e_mse_mm2:.2f} mm^2 (at {run.value:.4g})"


def front_lines(
    tuned: dict[str, dict], readings: dict[str, FrontReading], target: float, tolerance: float
) -> list[str]:
    """Claim 6's three readings per family, from every run the tuner made."""
    pid = readings["pid"].within
    lines = [
        f"| family (parameter) | runs / on the front | least P_used with e_mse <= {target:g} "
        f"mm^2 (headline) | N_shift there | energy / PID, shifts / PID | least P_used with "
        f"e_mse in {(1 - tolerance) * target:g}..{target:g} (band) | interpolated at exactly "
        f"{target:g} mm^2 |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind, reading in readings.items():
        run = reading.within
        shares = (
            f"{ratio(run.p_used_kw, pid.p_used_kw)}, {ratio(run.n_shift or 0, pid.n_shift or 0)}"
            if run is not None and pid is not None
            else "n/a"
        )
        at = reading.at_target_kw
        lines.append(
            f"| {NAMES[kind]} ({tuned[kind]['parameter'].split('.')[-1]}) | "
            f"{len(tuned[kind]['history'])} / {len(reading.front)} | {_run_cell(run)} | "
            f"{run.n_shift if run is not None else 'n/a'} | {shares} | "
            f"{_run_cell(reading.band)} | {'n/a' if at is None else f'{at:.3g} kW'} |"
        )
    return lines


def ladder_lines(ladders: list[dict]) -> list[str]:
    """One row per DE budget and controller, beside the exact solver, every rung on the
    same problems."""
    lines = [
        "| controller | DE maxiter x popsize | problems (hold / move / transition) | median "
        "time DE / exact | DE at the optimum: all (hold / move / transition) | DE excess "
        "cost, relative: median / p75 / p90; max (objective units) | DE broke the band "
        "where exact met it | exact never worse |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for lad in ladders:
        strata = " / ".join(str(lad["strata"][k]) for k in ("hold", "move", "transition"))
        for r in lad["rungs"]:
            excess = (
                "n/a"
                if r["excess_median"] is None
                else f"{_pct(r['excess_median'])} / {_pct(r['excess_p75'])} / "
                f"{_pct(r['excess_p90'])}; {r['excess_max']:.3g}"
            )
            shares = " / ".join(
                _pct(r[f"optimum_share_{k}"], 0) for k in ("hold", "move", "transition")
            )
            lines.append(
                f"| {NAMES[lad['controller']]} | {r['maxiter']} x {r['popsize']} | "
                f"{r['problems']} ({strata}) | {_seconds(r['de_time_median_s'])} / "
                f"{_seconds(r['exact_time_median_s'])} | {_pct(r['optimum_share'], 0)} "
                f"({shares}) | {excess} | {r['band_violations']} | "
                f"{'yes' if r['exact_never_worse'] else 'NO'} |"
            )
    return lines


def _pct(share: float | None, digits: int = 1) -> str:
    return "n/a" if share is None else f"{share * 100:.{digits}f} %"


def _seconds(t: float) -> str:
    return f"{t:.3g} s" if t >= 1 else f"{t * MS_PER_S:.3g} ms"


def residual_lines(rows: list[dict]) -> list[str]:
    """The energy balance's residual against drawn energy, net energy and valve loss."""

    def worst(key: str) -> tuple[float, str]:
        shares = [(abs(r["residual_kj"]) / max(abs(r[key]), 1e-12), r) for r in rows]
        share, row = max(shares, key=lambda item: item[0])
        return share, f"{NAMES[row['controller']]} {setting(row)}"

    lines = ["| residual against | largest share over the Table 3 runs | run |", "|---|---|---|"]
    for key, name in (
        ("drawn_kj", "energy drawn"),
        ("net_kj", "net energy (P_used)"),
        ("valve_loss_kj", "valve loss"),
    ):
        share, where = worst(key)
        lines.append(f"| {name} | {share * 100:.2f} % | {where} |")
    return lines
