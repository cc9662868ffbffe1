"""Markdown tables of the report: Table 3 (default and calibrated), tuning, DE ladder."""

from __future__ import annotations

from ..config import CONTROLLER_LABELS
from ..units import MS_PER_S

__all__ = [
    "NAMES",
    "setting",
    "table3_lines",
    "calibration_lines",
    "tuned_lines",
    "ladder_lines",
    "residual_lines",
    "ratio",
]

NAMES = CONTROLLER_LABELS  # the core's labels, by controller kind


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


def _cell(ours: float, paper: float, fmt: str) -> str:
    return f"{ours:{fmt}} / {paper:{fmt}} ({ratio(ours, paper)})"


def table3_lines(default: list[dict], calibrated: list[dict]) -> list[str]:
    """Table 3 on the default and on the calibrated model, each cell ours / paper."""
    lines = [
        "| controller | setting | P_used kW, default | P_used kW, calibrated | "
        "N_shift, default | N_shift, calibrated | e_mse mm^2, default | e_mse mm^2, calibrated "
        "| e_max mm, default | energy / PID*, default (paper) |",
        "|---|---|---|---|---|---|---|---|---|---|",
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
            f"{ratio(r['p_used_kw'], pid_star['p_used_kw'])} "
            f"({ratio(r['paper_p_used_kw'], pid_star['paper_p_used_kw'])}) |"
        )
    return lines


def calibration_lines(calibration: dict, bounds: dict[str, tuple[float, float]]) -> list[str]:
    """The fitted fields against their defaults and bounds, and the fit's cost."""
    lines = ["| field | default | calibrated | bounds |", "|---|---|---|---|"]
    for path, value in calibration["values"].items():
        low, high = bounds[path]
        edge = " (at a bound)" if min(value / low, high / value) < 1.01 else ""
        lines.append(
            f"| `{path}` | {calibration['start'][path]:.4g} | {value:.4g}{edge} | "
            f"{low:.3g} .. {high:.3g} |"
        )
    lines += [
        "",
        f"Log least squares over P_used and N_shift of the nine rows: cost "
        f"(half the sum of squared log residuals) {calibration['cost_start']:.3f} "
        f"with the defaults, {calibration['cost']:.3f} calibrated, after "
        f"{calibration['evaluations']} evaluations ({calibration['runs']} runs); "
        f"solver: {calibration['message']}.",
    ]
    return lines


def tuned_lines(tuned: dict[str, dict], target: float) -> list[str]:
    """The tuned rows, and for each controller its least energy within 10 % of the
    target among every run the tuner made."""
    pid = tuned["pid"]
    lines = [
        "| controller | parameter = value | P_used kW | e_mse mm^2 | e_max mm | N_shift | "
        "energy / PID | shifts / PID | runs | least P_used with e_mse in 0.9..1.0 x target |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, r in tuned.items():
        band = [(p, v, e) for v, e, p in r["history"] if 0.9 * target <= e <= target]
        near = (
            f"{band and min(band)[0]:.2f} kW at {min(band)[1]:.4g} ({min(band)[2]:.2f} mm^2)"
            if band
            else "none tried"
        )
        lines.append(
            f"| {NAMES[kind]} | {r['parameter'].split('.')[-1]} = {r['value']:.4g}"
            f"{'' if r['met'] else ' (target not met)'} | {r['p_used_kw']:.2f} | "
            f"{r['e_mse_mm2']:.2f} | {r['e_max_mm']:.2f} | {r['n_shift']} | "
            f"{ratio(r['p_used_kw'], pid['p_used_kw'])} | "
            f"{ratio(r['n_shift'], pid['n_shift'])} | {len(r['history'])} | {near} |"
        )
    return lines


def ladder_lines(ladders: list[dict]) -> list[str]:
    """One row per DE budget and controller, beside the exact solver."""
    lines = [
        "| controller | DE maxiter x popsize | problems | median time DE / exact | "
        "DE at the optimum | DE excess cost: median (relative) / max (objective units) | "
        "DE broke the band where exact met it | exact never worse |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for lad in ladders:
        for r in lad["rungs"]:
            excess = (
                "n/a"
                if r["excess_median"] is None
                else f"{r['excess_median'] * 100:.1f} % / {r['excess_max']:.3g}"
            )
            lines.append(
                f"| {NAMES[lad['controller']]} | {r['maxiter']} x {r['popsize']} | "
                f"{r['problems']} | {_seconds(r['de_time_median_s'])} / "
                f"{_seconds(r['exact_time_median_s'])} | {r['optimum_share'] * 100:.0f} % | "
                f"{excess} | {r['band_violations']} | "
                f"{'yes' if r['exact_never_worse'] else 'NO'} |"
            )
    return lines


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
