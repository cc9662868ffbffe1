"""The paper's six claims (GUIDE section 3), each judged from the measured data."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import spearmanr

__all__ = ["Claim", "judge_claims", "trend"]

SEVERAL = 3.0  # "several times": at least this ratio


@dataclass
class Claim:
    """One claim, whether our data reproduce it, and the numbers behind the verdict."""

    number: int
    text: str
    reproduced: bool
    evidence: str

    def __post_init__(self):
        self.reproduced = bool(self.reproduced)  # numpy comparisons give numpy bools


def trend(x, y) -> float:
    """Spearman rank correlation of ``y`` against ``x`` (+1 rising, -1 falling)."""
    if len(x) < 3:
        return float(np.sign(y[-1] - y[0]))
    return float(spearmanr(x, y).statistic)


def _rows(study_rows: list[dict]):
    x = np.array([r["value"] for r in study_rows], dtype=float)
    mse = np.array([r["e_mse_mm2"] for r in study_rows], dtype=float)
    power = np.array([r["p_used_kw"] for r in study_rows], dtype=float)
    return x, mse, power


def _tradeoff(number, text, rows, name) -> Claim:
    x, mse, power = _rows(rows)
    t_e, t_p = trend(x, mse), trend(x, power)
    ok = t_e > 0.5 and t_p < -0.5
    return Claim(number, text, ok,
                 f"over {name} = {x.min():g}..{x.max():g}: e_mse {mse[0]:.3g} -> {mse[-1]:.3g} "
                 f"mm^2 (rank trend {t_e:+.2f}), P_used {power[0]:.3g} -> {power[-1]:.3g} kW "
                 f"(rank trend {t_p:+.2f})")


def judge_claims(study_rows: dict[str, list[dict]], tuned: dict[str, dict]) -> list[Claim]:
    """Judge claims 1-6 from the study rows and the three tuned Table 3 rows.

    Parameters
    ----------
    study_rows : dict
        Study key (fig6a, fig6b, fig7a, fig7b, fig8) to rows with value, e_mse_mm2,
        p_used_kw.
    tuned : dict
        Controller kind (mpc1, mpc2, pid) to the metrics of its run tuned to the common
        error target.
    """
    claims = []
    x, mse, _ = _rows(study_rows["fig6a"])
    at_half = mse[np.argmin(np.abs(x - 0.5))]
    gain_to_half = mse[0] - at_half
    beyond = at_half - mse[x >= 0.5].min()
    ok = gain_to_half > 0 and beyond <= 0.25 * gain_to_half
    claims.append(Claim(
        1, "Fig. 6a: MSE falls as T_H grows and stops improving past about 0.5 s", ok,
        f"e_mse {mse[0]:.3g} mm^2 at T_H = {x[0]:g} s, {at_half:.3g} at 0.5 s; the best "
        f"beyond 0.5 s improves it by {beyond:.3g} mm^2 more "
        f"({beyond / gain_to_half * 100 if gain_to_half > 0 else float('nan'):.0f} % of the "
        f"gain up to 0.5 s; reproduced when at most 25 %)"))
    x, mse, power = _rows(study_rows["fig6b"])
    t_e, t_p = trend(x, mse), trend(x, power)
    claims.append(Claim(
        2, "Fig. 6b: MSE rises and energy falls as T_s grows", t_e > 0.5 and t_p < -0.5,
        f"over T_s = {x.min():g}..{x.max():g} s: e_mse {mse[0]:.3g} -> {mse[-1]:.3g} mm^2 "
        f"(rank trend {t_e:+.2f}), P_used {power[0]:.3g} -> {power[-1]:.3g} kW "
        f"(rank trend {t_p:+.2f})"))
    claims.append(_tradeoff(3, "Fig. 7a: raising W1 lowers energy and raises the error",
                            study_rows["fig7a"], "W1"))
    claims.append(_tradeoff(4, "Fig. 7b: raising delta lowers energy and raises the error",
                            study_rows["fig7b"], "delta [mm]"))
    claims.append(_tradeoff(5, "Fig. 8: raising W4 lowers PID+FSA energy and raises its error",
                            study_rows["fig8"], "W4"))
    pid = tuned["pid"]
    ratios = {k: (pid["p_used_kw"] / max(tuned[k]["p_used_kw"], 1e-12),
                  pid["n_shift"] / max(tuned[k]["n_shift"], 1)) for k in ("mpc1", "mpc2")}
    ok = all(e >= SEVERAL and s >= SEVERAL for e, s in ratios.values())
    claims.append(Claim(
        6, "Tab. 3: tuned to the same error, MPC1 and MPC2 use several times less energy than "
        "PID+FSA, with several times fewer shifts", ok,
        "; ".join(f"{k.upper()}: {ratios[k][0]:.1f}x less energy, {ratios[k][1]:.1f}x fewer "
                  f"shifts at e_mse {tuned[k]['e_mse_mm2']:.2f} mm^2" for k in ratios)
        + f" (PID+FSA at e_mse {pid['e_mse_mm2']:.2f} mm^2; 'several' read as >= "
          f"{SEVERAL:g}x; paper: about 10x and 6x)"))
    return claims
