"""The paper's six claims, each judged from the measured data by a stated rule.

Rules (printed in the report):

* Only points where the controller still tracks count: e_max at most
  :data:`TRACKING_E_MAX_MM` (the paper's worst Table 3 row reaches 9.3 mm); a point
  beyond it has lost the reference and says nothing about a trade-off.
* A trend is "rising" (or "falling") when the Spearman rank correlation over those
  points is at least +0.5 (at most -0.5) and stays so with any one point dropped
  (leave-one-out), so that no single point makes the verdict.
* Claim 6, read on each family's energy-against-error front (its non-dominated runs):
  the least energy with e_mse at most the target, and the energy and shift ratios at
  least :data:`SEVERAL`. The tuner's band (within :data:`TUNED_TOLERANCE` below the
  target) and the energy interpolated at exactly the target go beside it
  (:mod:`.fronts`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import spearmanr

from .fronts import FrontReading, Run, read_front, runs_from_history

__all__ = [
    "Claim",
    "claim6_readings",
    "direction",
    "judge_claims",
    "robust_trend",
    "tracking_rows",
    "tradeoff",
    "TRACKING_E_MAX_MM",
    "TREND_THRESHOLD",
    "TUNED_TOLERANCE",
    "SEVERAL",
]

SEVERAL = 3.0  # "several times": at least this ratio
TRACKING_E_MAX_MM = 15.0
TREND_THRESHOLD = 0.5
TUNED_TOLERANCE = 0.10  # the tuner's band: e_mse within 10 % below the target
PLATEAU_SHARE = 0.25  # claim 1: past 0.5 s at most this share of the gain up to 0.5 s


@dataclass
class Claim:
    """One claim, whether our data reproduce it, and the numbers behind the verdict.

    ``indicative`` marks a verdict from a smoke test (``--quick``): short runs on small
    grids that cannot support a claim either way.
    """

    number: int
    text: str
    reproduced: bool
    evidence: str
    indicative: bool = False

    def __post_init__(self):
        self.reproduced = bool(self.reproduced)  # numpy comparisons give numpy bools


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    if len(x) < 3:
        return float(np.sign((y[-1] - y[0]) * (x[-1] - x[0]))) if len(x) == 2 else 0.0
    if np.ptp(y) == 0:
        return 0.0
    return float(spearmanr(x, y).statistic)


def robust_trend(x, y) -> tuple[float, float, float]:
    """Spearman of ``y`` against ``x`` over all points, and its least and largest value
    with any one point left out (all three equal for fewer than three points)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    full = _spearman(x, y)
    if len(x) < 3:
        return full, full, full
    loo = [_spearman(np.delete(x, i), np.delete(y, i)) for i in range(len(x))]
    return full, min(loo), max(loo)


def direction(x, y, sign: int) -> tuple[bool, str]:
    """Whether ``y`` robustly rises (``sign`` +1) or falls (-1) with ``x``, and why."""
    full, low, high = robust_trend(x, y)
    worst = low if sign > 0 else high
    ok = len(x) >= 3 and sign * full >= TREND_THRESHOLD and sign * worst >= TREND_THRESHOLD
    return ok, f"rank trend {full:+.2f}, leave-one-out {low:+.2f}..{high:+.2f}"


def tracking_rows(rows: list[dict]) -> tuple[list[dict], list[dict]]:
    """Split ``rows`` into those that still track (completed, e_max within the limit) and
    the rest."""

    def tracks(r: dict) -> bool:
        return r.get("status", "completed") == "completed" and (
            r.get("e_max_mm", 0.0) <= TRACKING_E_MAX_MM
        )

    return [r for r in rows if tracks(r)], [r for r in rows if not tracks(r)]


def _arrays(rows: list[dict]):
    x = np.array([r["value"] for r in rows], dtype=float)
    mse = np.array([r["e_mse_mm2"] for r in rows], dtype=float)
    power = np.array([r["p_used_kw"] for r in rows], dtype=float)
    return x, mse, power


def _dropped(lost: list[dict], name: str) -> str:
    if not lost:
        return ""
    return "; not tracking, left out: " + ", ".join(
        f"{name} = {r['value']:g} (e_max {r['e_max_mm']:.3g} mm, e_mse {r['e_mse_mm2']:.3g} "
        f"mm^2, P_used {r['p_used_kw']:.3g} kW)"
        for r in lost
    )


def tradeoff(number: int, text: str, rows: list[dict], name: str) -> Claim:
    """Energy falls and error rises with the parameter, over the tracking points."""
    kept, lost = tracking_rows(rows)
    x, mse, power = _arrays(kept)
    if len(kept) < 3:
        return Claim(
            number, text, False, f"only {len(kept)} points still track" + _dropped(lost, name)
        )
    ok_e, why_e = direction(x, mse, +1)
    ok_p, why_p = direction(x, power, -1)
    return Claim(
        number,
        text,
        ok_e and ok_p,
        f"over {name} = {x.min():g}..{x.max():g} ({len(kept)} tracking points): "
        f"e_mse {', '.join(f'{v:.3g}' for v in mse)} mm^2 ({why_e}); P_used "
        f"{', '.join(f'{v:.3g}' for v in power)} kW ({why_p})" + _dropped(lost, name),
    )


def _claim1(rows: list[dict]) -> Claim:
    text = "Fig. 6a: MSE falls as T_H grows and stops improving past about 0.5 s"
    kept, lost = tracking_rows(rows)
    x, mse, _ = _arrays(kept)
    if len(kept) < 3 or x.min() >= 0.5 or x.max() < 0.5:
        return Claim(
            1, text, False, f"{len(kept)} tracking points do not span 0.5 s" + _dropped(lost, "T_H")
        )
    at_half = mse[np.argmin(np.abs(x - 0.5))]
    gain_to_half = mse[0] - at_half
    beyond = at_half - mse[x >= 0.5].min()
    falls, why = direction(x[x <= 0.5], mse[x <= 0.5], -1)
    ok = falls and gain_to_half > 0 and beyond <= PLATEAU_SHARE * gain_to_half
    share = beyond / gain_to_half * 100 if gain_to_half > 0 else float("nan")
    return Claim(
        1,
        text,
        ok,
        f"e_mse {mse[0]:.3g} mm^2 at T_H = {x[0]:g} s, {at_half:.3g} at 0.5 s "
        f"(up to 0.5 s: {why}); the best beyond 0.5 s improves it by {beyond:.3g} "
        f"mm^2 more ({share:.0f} % of the gain up to 0.5 s; reproduced when at "
        f"most {PLATEAU_SHARE * 100:.0f} %)" + _dropped(lost, "T_H"),
    )


def _family_runs(row: dict) -> list[Run]:
    """Every run the tuner made for a family, or its tuned row alone without a history."""
    history = row.get("history") or [
        (row.get("value", 0.0), row["e_mse_mm2"], row["p_used_kw"], row["n_shift"])
    ]
    return runs_from_history(history)


def _ratios(label: str, energies: dict[str, float | None]) -> str | None:
    """``label: MPC1 a x, MPC2 b x`` (PID's energy over each MPC's), None if one is missing."""
    pid = energies["pid"]
    if pid is None or any(energies[k] is None for k in ("mpc1", "mpc2")):
        return None
    return f"{label}: " + ", ".join(
        f"{k.upper()} {pid / max(energies[k] or 0.0, 1e-12):.1f}x" for k in ("mpc1", "mpc2")
    )


def _beside(readings: dict[str, FrontReading], within: dict[str, Run], target: float) -> str:
    """The band and exactly-at-target readings, and the PID neighbour spread."""
    band = _ratios(
        f"band {(1 - TUNED_TOLERANCE) * target:g}..{target:g} mm^2",
        {k: r.band.p_used_kw if r.band else None for k, r in readings.items()},
    )
    exact = _ratios(
        f"interpolated at exactly {target:g} mm^2",
        {k: r.at_target_kw for k, r in readings.items()},
    )
    parts = [p for p in (band, exact) if p]
    pid, neighbours = within["pid"], readings["pid"].neighbours
    if len(neighbours) > 1:
        low = min(r.p_used_kw for r in neighbours)
        high = max(r.p_used_kw for r in neighbours)
        spans = ", ".join(
            f"{k.upper()} {low / within[k].p_used_kw:.1f}x..{high / within[k].p_used_kw:.1f}x"
            for k in ("mpc1", "mpc2")
        )
        parts.append(
            f"PID energy over the {len(neighbours)} runs next to the read one in parameter "
            f"({neighbours[0].value:.4g}..{neighbours[-1].value:.4g}): {low:.3g}..{high:.3g} "
            f"kW ({(low / pid.p_used_kw - 1) * 100:+.0f} %..{(high / pid.p_used_kw - 1) * 100:+.0f}"
            f" % of it), so the energy ratio spans {spans}"
        )
    return "; ".join(parts)


def claim6_readings(tuned: dict[str, dict], target: float) -> dict[str, FrontReading]:
    """Each family's front and its readings at ``target`` from the tuner's runs."""
    return {k: read_front(_family_runs(row), target, TUNED_TOLERANCE) for k, row in tuned.items()}


def _claim6(tuned: dict[str, dict], target: float) -> Claim:
    text = (
        "Tab. 3: tuned to the same error, MPC1 and MPC2 use several times less energy than "
        "PID+FSA, with several times fewer shifts"
    )
    readings = claim6_readings(tuned, target)
    within = {k: r.within for k, r in readings.items() if r.within is not None}
    if len(within) < len(readings):
        missing = ", ".join(k.upper() for k in readings if k not in within)
        return Claim(6, text, False, f"no run with e_mse <= {target:g} mm^2: {missing}")
    pid = within["pid"]
    ratios = {
        k: (
            pid.p_used_kw / max(within[k].p_used_kw, 1e-12),
            (pid.n_shift or 0) / max(within[k].n_shift or 1, 1),
        )
        for k in ("mpc1", "mpc2")
    }
    several = all(e >= SEVERAL and s >= SEVERAL for e, s in ratios.values())
    evidence = (
        f"on each family's front, the least P_used with e_mse <= {target:g} mm^2: "
        + ", ".join(
            f"{k.upper()} {r.p_used_kw:.3g} kW at {r.e_mse_mm2:.2f} mm^2 "
            f"(parameter {r.value:.4g}, {r.n_shift} shifts)"
            for k, r in within.items()
        )
        + "; "
        + "; ".join(
            f"{k.upper()}: {e:.1f}x less energy, {s:.1f}x fewer shifts"
            for k, (e, s) in ratios.items()
        )
        + f" ('several' read as >= {SEVERAL:g}x; paper: about 10x and 6x)"
    )
    beside = _beside(readings, within, target)
    if beside:
        evidence += ". Beside it: " + beside
    return Claim(6, text, several, evidence)


def judge_claims(
    study_rows: dict[str, list[dict]],
    tuned: dict[str, dict],
    target_e_mse_mm2: float,
    indicative: bool = False,
) -> list[Claim]:
    """Judge claims 1-6 from the study rows and the three tuned Table 3 rows.

    Parameters
    ----------
    study_rows : dict
        Study key (fig6a, fig6b, fig7a, fig7b, fig8) to rows with value, e_mse_mm2,
        e_max_mm, p_used_kw (and status).
    tuned : dict
        Controller kind (mpc1, mpc2, pid) to the metrics of its run tuned to the
        target error.
    target_e_mse_mm2 : float
        The common error the tuned runs were tuned for.
    indicative : bool
        Mark every verdict as indicative only (smoke-test data).
    """
    claims = [
        _claim1(study_rows["fig6a"]),
        tradeoff(
            2, "Fig. 6b: MSE rises and energy falls as T_s grows", study_rows["fig6b"], "T_s [s]"
        ),
        tradeoff(
            3, "Fig. 7a: raising W1 lowers energy and raises the error", study_rows["fig7a"], "W1"
        ),
        tradeoff(
            4,
            "Fig. 7b: raising delta lowers energy and raises the error",
            study_rows["fig7b"],
            "delta [mm]",
        ),
        tradeoff(
            5,
            "Fig. 8: raising W4 lowers PID+FSA energy and raises its error",
            study_rows["fig8"],
            "W4",
        ),
        _claim6(tuned, target_e_mse_mm2),
    ]
    for claim in claims:
        claim.indicative = indicative
    return claims
