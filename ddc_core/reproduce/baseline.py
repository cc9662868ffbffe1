"""A fair PID+FSA baseline: the FSA period against the loop's stability and the actuator.

The FSA (eq. 21) picks a level every ``fsa_period_s`` and holds it: a zero-order hold
on the PID's force demand, which costs the loop phase (about a delay of half the
period). This module gives, per FSA period,

* the sampled loop's margins (python-control): the open loop of Fig. 4c times the hold,
  once as the exact ZOH frequency response ``(1 - exp(-s T)) / (s T)`` and once as a
  delay of ``T / 2`` (5th-order Pade), with the force lag measured from the plant;
* whether the period respects the actuator: a 160 bar shift of chamber 1 on the
  hydraulic plant, load held still, must settle (within 1 bar of its line) inside one
  period, measured on the model at hand, never assumed;
* energy and error of PID+FSA over W4 at that period (runs made by ``ddc reproduce``);

and reads "MPC against the best PID+FSA that the actuator allows": each family on its
energy-against-error front at the common error, the PID family over every allowed
period and W4.
"""

from __future__ import annotations

from dataclasses import asdict

import control
import numpy as np

from ..config import PidFsaConfig, SimulationConfig, SystemConfig
from ..levels import ForceLevels
from ..plant_kernels import SHIFT_SETTLE_PA
from ..plants import Plant
from ..sweeps import apply_overrides
from .control_figures import transfer_functions
from .fronts import Run, least_within, runs_from_history
from .studies import base_config

__all__ = [
    "PERIODS_S",
    "W4_VALUES",
    "shift_response",
    "sampled_margins",
    "period_configs",
    "baseline_study",
    "fair_ratios",
    "baseline_models",
]

PERIODS_S = [0.01, 0.02, 0.03, 0.04, 0.05]
W4_VALUES = [0.0, 25.0, 50.0, 100.0, 180.0, 300.0, 500.0, 800.0]
QUICK_PERIODS_S = [0.02, 0.05]
QUICK_W4_VALUES = [0.0, 180.0]
_OMEGA_RAD_S = np.logspace(0, 2.5, 4000)  # 1-316 rad/s: both crossovers lie in 10-50
_SHIFT_STEP_S = 1e-5
_HELD_MASS_KG = 1e9  # the load held still: the shift alone


def shift_response(system: SystemConfig, duration_s: float = 0.2) -> dict[str, float]:
    """Chamber 1 shifted from the lowest to the highest line, load held still.

    Returns the time to 63 % of the step (the force lag's tau_f seen by the loop) and
    the settling time (within ``SHIFT_SETTLE_PA`` of the new line), both in seconds.
    """
    held = system.model_copy(update={"mass_kg": _HELD_MASS_KG})
    levels = ForceLevels.from_system(held)
    low, high = 0, len(system.line_pressures_pa) - 1
    lines = [tuple(row) for row in levels.lines.tolist()]
    rest = (low,) * (len(system.chamber_areas_m2) - 1)
    start, end = lines.index((low, *rest)) + 1, lines.index((high, *rest)) + 1
    plant = Plant(held, "hydraulic", _SHIFT_STEP_S)
    plant.reset(start)
    n = int(round(duration_s / _SHIFT_STEP_S))
    rec = np.zeros((n, 3 + plant.n_chambers + plant.n_lines))
    plant.advance(end, n, rec, np.zeros(n, dtype=np.int64), 0, 1)
    p = rec[:, 3]
    p0, p1 = system.line_pressures_pa[low], system.line_pressures_pa[high]
    t = np.arange(1, n + 1) * _SHIFT_STEP_S
    outside = np.flatnonzero(np.abs(p1 - p) >= SHIFT_SETTLE_PA)
    settled = t[outside[-1] + 1] if outside.size and outside[-1] + 1 < n else float("nan")
    rise = t[np.argmax(p - p0 >= 0.632 * (p1 - p0))]
    return {"tau_63_s": float(rise), "settle_s": float(settled)}


def sampled_margins(
    system: SystemConfig, pid: PidFsaConfig, tau_f_s: float, period_s: float
) -> dict[str, float | bool]:
    """Gain (dB) and phase (deg) margins of Fig. 4c's loop with the FSA's hold of
    ``period_s``: as a ZOH and as a delay of half the period; ``stable`` when both
    ZOH margins are positive."""
    loop = transfer_functions(system, pid, tau_f_s)["L"]
    response = np.squeeze(control.frequency_response(loop, _OMEGA_RAD_S).complex)
    s_t = 1j * _OMEGA_RAD_S * period_s
    zoh = control.frd(response * (1 - np.exp(-s_t)) / s_t, _OMEGA_RAD_S)
    gm, pm, _, w_pc, w_gc, _ = control.stability_margins(zoh)
    delay = control.tf(*control.pade(period_s / 2, 5))
    gm_d, pm_d, _, _ = control.margin(loop * delay)
    zoh_gm_db = float(20 * np.log10(gm))
    return {
        "zoh_gain_margin_db": zoh_gm_db,
        "zoh_phase_margin_deg": float(pm),
        "zoh_phase_crossover_rad_s": float(w_pc),
        "zoh_gain_crossover_rad_s": float(w_gc),
        "delay_gain_margin_db": float(20 * np.log10(gm_d)),
        "delay_phase_margin_deg": float(pm_d),
        "stable": bool(zoh_gm_db > 0 and pm > 0),
    }


def period_configs(quick: bool, system: dict | None = None) -> list[SimulationConfig]:
    """PID+FSA on the hydraulic plant for every (period, W4), period-major, on the
    default system or with ``system`` fields replaced."""
    periods, w4s = (QUICK_PERIODS_S, QUICK_W4_VALUES) if quick else (PERIODS_S, W4_VALUES)
    base = base_config({"kind": "pid"}, "hydraulic", quick)
    return [
        apply_overrides(base, {"controller.fsa_period_s": t, "controller.w4": w4} | (system or {}))
        for t in periods
        for w4 in w4s
    ]


def baseline_study(system: SystemConfig, rows: list[dict], pid: PidFsaConfig | None = None) -> dict:
    """Per FSA period: margins, the actuator check and the runs over W4.

    Parameters
    ----------
    system : SystemConfig
        The model (default or calibrated) the runs were made on.
    rows : list of dict
        One row per run of :func:`period_configs`, each with ``fsa_period_s``, ``w4``,
        ``e_mse_mm2``, ``e_max_mm``, ``p_used_kw``, ``n_shift`` and ``status``.
    """
    pid = pid or PidFsaConfig()
    shift = shift_response(system)
    periods = []
    for period in sorted({r["fsa_period_s"] for r in rows}):
        periods.append(
            {
                "fsa_period_s": period,
                "margins": sampled_margins(system, pid, shift["tau_63_s"], period),
                "respects_settling": bool(period >= shift["settle_s"]),
                "runs": [r for r in rows if r["fsa_period_s"] == period],
            }
        )
    return {"shift": shift, "periods": periods}


def fair_ratios(study: dict, mpc_runs: dict[str, list[Run]], target: float) -> dict:
    """PID+FSA's least energy with e_mse <= ``target`` over every (period, W4) the
    actuator allows, against each MPC family's least on its front."""
    allowed = [
        (p["fsa_period_s"], Run(r["w4"], r["e_mse_mm2"], r["p_used_kw"], r["n_shift"]))
        for p in study["periods"]
        if p["respects_settling"]
        for r in p["runs"]
        if r["status"] == "completed" and r["e_mse_mm2"] <= target
    ]
    period, pid = min(allowed, key=lambda c: c[1].p_used_kw, default=(None, None))
    best = {k: least_within(runs, target) for k, runs in mpc_runs.items()}
    return {
        "pid": asdict(pid) if pid else None,
        "pid_period_s": period,
        "mpc": {k: asdict(run) if run else None for k, run in best.items()},
        "ratios": {
            k: pid.p_used_kw / run.p_used_kw if pid and run else None for k, run in best.items()
        },
    }


def baseline_models(
    study_rows: list[dict],
    calibration: dict,
    tuned: dict,
    calibrated_rows: list[dict],
    target: float,
) -> dict:
    """The FSA-period study on the default and the calibrated model, each with MPC
    against the best PID+FSA the actuator allows (MPC families: the tuner's runs on the
    default model, the calibrated Table 3 rows on the calibrated one)."""
    calibrated = apply_overrides(SimulationConfig(), calibration["values"]).system
    calibrated_mpc = {
        k: [
            Run(0.0, r["e_mse_mm2"], r["p_used_kw"], r["n_shift"])
            for r in calibrated_rows
            if r["controller"] == k
        ]
        for k in ("mpc1", "mpc2")
    }
    models = {
        "default": (
            SystemConfig(),
            study_rows,
            {k: runs_from_history(tuned[k]["history"]) for k in ("mpc1", "mpc2")},
        ),
        "calibrated": (calibrated, calibration["period_rows"], calibrated_mpc),
    }
    out = {}
    for name, (system, rows, mpc_runs) in models.items():
        study = baseline_study(system, rows)
        out[name] = study | {"fair": fair_ratios(study, mpc_runs, target)}
    return out
