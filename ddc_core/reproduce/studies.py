"""The paper's parameter studies (Fig. 6-8) and Table 3, as sweeps over one base config.

Plants: Fig. 6 uses the ideal force (the paper says so); Fig. 7, Fig. 8 and Table 3 use
the hydraulic plant (the paper's Table 3 and Fig. 8 are on the full model; Fig. 7 is not
stated, and the hydraulic plant keeps it comparable with Table 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..calibrate import CalibrationTarget, FitParameter
from ..config import (
    MAX_HORIZON_STEPS,
    SimulationConfig,
    SystemConfig,
    TrajectoryConfig,
    TrajectorySegment,
    snap_horizon_s,
)
from ..sweeps import apply_overrides
from ..tuning import scan_grid
from ..units import MM_PER_M
from .paper_data import TABLE3

__all__ = [
    "Study",
    "studies",
    "table3_configs",
    "table3_overrides",
    "table3_targets",
    "quick_trajectory",
    "base_config",
    "tuning_plan",
    "calibrated_fields",
    "FIG6B_SMALLEST_TS_S",
    "FIG6B_BUDGET_S",
]

# Fig. 6b starts at the paper's 0.02 s: T_H = 1 s there needs N = 50 steps, whose exact
# optimum can take far longer than a step, so that point runs the exact solver in
# anytime mode with a budget of one step (20 ms); the report gives the share of its
# steps proven optimal and its worst gap.
FIG6B_SMALLEST_TS_S = 0.02
FIG6B_BUDGET_S = 0.02  # anytime budget a step at the smallest T_s


@dataclass
class Study:
    """One figure panel: a parameter path, its values and the configs they give."""

    key: str
    title: str
    parameter: str
    unit: str
    values: list[float]
    configs: list[SimulationConfig]
    log_x: bool = False
    notes: list[str] = field(default_factory=list)


def quick_trajectory() -> TrajectoryConfig:
    """An 8 s trajectory (hold, one move, hold, back) for ``--quick`` runs."""
    segments = [(1, 0.0), (3, 0.05), (1, 0.05), (3, 0.0)]
    return TrajectoryConfig(
        segments=[TrajectorySegment(duration_s=d, target_m=x) for d, x in segments]
    )


def base_config(controller: dict, plant: str, quick: bool) -> SimulationConfig:
    """A run of ``controller`` on ``plant`` over the default (or quick) trajectory."""
    data = {"controller": controller, "plant": {"kind": plant}, "output_rate_hz": 50.0}
    if quick:
        data["trajectory"] = quick_trajectory()
    return SimulationConfig.model_validate(data)


def studies(quick: bool) -> list[Study]:
    """Fig. 6a, 6b, 7a, 7b and 8 as lists of configs."""
    th_values = [0.1, 0.3, 0.5, 1.0] if quick else [0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0]
    ts_values = (
        [0.05, 0.1, 0.2]
        if quick
        else [FIG6B_SMALLEST_TS_S, 0.04, 0.05, 0.075, 0.1, 0.15, 0.2, 0.25, 0.3]
    )
    w1_values = [0.0, 1e-5, 1e-4] if quick else [0.0, 2e-6, 5e-6, 1e-5, 2e-5, 5e-5, 1e-4, 2e-4]
    delta_mm = [1.0, 3.0, 10.0] if quick else [0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0]
    w4_values = [0.0, 75.0, 300.0] if quick else [0.0, 25.0, 50.0, 75.0, 100.0, 180.0, 300.0, 500.0]
    mpc1 = {"kind": "mpc1", "w1": 0.0}
    fig6a = Study(
        "fig6a",
        "Fig. 6a: MPC1 (W1 = 0), ideal force, T_s = 0.1 s",
        "T_H",
        "s",
        th_values,
        [
            base_config(mpc1 | {"horizon_s": th, "sample_time_s": 0.1}, "ideal", quick)
            for th in th_values
        ],
    )
    ts_configs, notes = [], []
    for ts in ts_values:
        th = snap_horizon_s(1.0, ts)
        if abs(th - 1.0) > 1e-9:
            notes.append(
                f"T_s = {ts:g} s runs with T_H = {th:.3g} s "
                f"(a whole number of steps, at most {MAX_HORIZON_STEPS})"
            )
        budget = {"time_budget_s": FIG6B_BUDGET_S} if ts == FIG6B_SMALLEST_TS_S else {}
        if budget:
            notes.append(
                f"T_s = {ts:g} s (N = {round(th / ts)}) runs the exact solver in anytime "
                f"mode, {FIG6B_BUDGET_S * 1e3:g} ms a step"
            )
        ts_configs.append(
            base_config(mpc1 | {"horizon_s": th, "sample_time_s": ts} | budget, "ideal", quick)
        )
    fig6b = Study(
        "fig6b",
        "Fig. 6b: MPC1 (W1 = 0), ideal force, T_H = 1 s",
        "T_s",
        "s",
        ts_values,
        ts_configs,
        notes=notes,
    )
    fig7a = Study(
        "fig7a",
        "Fig. 7a: MPC1, hydraulic plant",
        "W1",
        "",
        w1_values,
        [base_config({"kind": "mpc1", "w1": w1}, "hydraulic", quick) for w1 in w1_values],
        log_x=True,
    )
    fig7b = Study(
        "fig7b",
        "Fig. 7b: MPC2, hydraulic plant",
        "delta",
        "mm",
        delta_mm,
        [
            base_config({"kind": "mpc2", "delta_m": d / MM_PER_M}, "hydraulic", quick)
            for d in delta_mm
        ],
    )
    fig8 = Study(
        "fig8",
        "Fig. 8: PID+FSA (FSA period 50 ms), hydraulic plant",
        "W4",
        "N/J",
        w4_values,
        [base_config({"kind": "pid", "w4": w4}, "hydraulic", quick) for w4 in w4_values],
    )
    return [fig6a, fig6b, fig7a, fig7b, fig8]


def table3_overrides() -> list[dict[str, Any]]:
    """The controller of each of the paper's nine Table 3 rows, as config overrides."""
    rows: list[dict[str, Any]] = []
    for kind, w1, w4, delta_mm, *_ in TABLE3:
        if kind == "mpc1":
            rows.append({"controller.kind": kind, "controller.w1": w1})
        elif kind == "mpc2" and delta_mm is not None:
            rows.append({"controller.kind": kind, "controller.delta_m": delta_mm / MM_PER_M})
        else:
            rows.append({"controller.kind": kind, "controller.w4": w4})
    return rows


def table3_configs(quick: bool, system: dict | None = None) -> list[SimulationConfig]:
    """The paper's nine Table 3 rows (T_H = 0.5 s, T_s = 0.1 s, hydraulic plant), on the
    default system or with ``system`` fields replaced (a calibrated one)."""
    base = base_config({"kind": "pid"}, "hydraulic", quick)
    return [apply_overrides(base, row | (system or {})) for row in table3_overrides()]


def table3_targets() -> list[CalibrationTarget]:
    """Table 3 as calibration targets: each row's P_used, N_shift, e_mse and e_max."""
    return [
        CalibrationTarget(
            row,
            {
                "p_used_kw": ref[4],
                "e_mse_mm2": ref[5],
                "e_max_mm": ref[6],
                "n_shift": float(ref[7]),
            },
        )
        for row, ref in zip(table3_overrides(), TABLE3, strict=True)
    ]


def calibrated_fields(system: SystemConfig | None = None) -> list[FitParameter]:
    """What the paper leaves open and the energy depends on, within bounds that follow
    its system: dead volume 0.25 L up to the smallest chamber's working volume
    ``A_i L0`` (the paper's "short hoses": no chamber holds more dead oil than it
    sweeps; widen it with ``ddc calibrate --fit``), effective bulk modulus 0.4-1.6 GPa
    (oil with hoses and some air), valve 40-600 L/min at 5 bar."""
    system = system or SystemConfig()
    swept = min(system.chamber_areas_m2) * system.half_length_m
    return [
        FitParameter("system.dead_volume_m3", 0.25e-3, swept),
        FitParameter("system.bulk_modulus_pa", 0.4e9, 1.6e9),
        FitParameter("system.valve_kv", 40 / 60e3 / 5e5**0.5, 600 / 60e3 / 5e5**0.5),
    ]


def tuning_plan(quick: bool) -> list[tuple[str, str, list[float], bool]]:
    """Re-tuning of the starred rows: (kind, parameter path, scan grid, log scale)."""
    points = 5 if quick else 9
    return [
        ("mpc1", "controller.w1", scan_grid(0.0, 1e-3, points + 1, True), True),
        ("mpc2", "controller.delta_m", scan_grid(0.5e-3, 10e-3, points, True), True),
        ("pid", "controller.w4", scan_grid(0.0, 400.0, points, False), False),
    ]
