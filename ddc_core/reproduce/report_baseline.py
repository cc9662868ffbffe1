"""The report's section on the PID+FSA baseline: the FSA period, the loop's margins, the
actuator's settling time, and MPC against the best PID+FSA the actuator allows."""

from __future__ import annotations

from .claims import direction, tracking_rows, tradeoff

__all__ = ["baseline_lines", "fair_sentence", "energy_shape"]

_MODELS = {"default": "default model", "calibrated": "calibrated model"}


def energy_shape(runs: list[dict]) -> dict:
    """How P_used moves with W4 over the runs that still track: whether it falls by
    claim 5's trend rule, its largest rise between neighbouring W4 (kW), and claim 5's
    full verdict (energy falls and error rises)."""
    kept, _ = tracking_rows(runs)
    kept = sorted(kept, key=lambda r: r["w4"])
    power = [r["p_used_kw"] for r in kept]
    falls, _ = direction([r["w4"] for r in kept], power, -1)
    rises = [b - a for a, b in zip(power, power[1:], strict=False)]
    claim5 = tradeoff(5, "", [r | {"value": r["w4"]} for r in runs], "W4").reproduced
    return {"falls": falls, "largest_rise_kw": max([0.0, *rises]), "claim5": claim5}


def _margins_lines(name: str, study: dict) -> list[str]:
    shift = study["shift"]
    lines = [
        f"**{_MODELS[name].capitalize()}.** A 160 bar shift of chamber 1 (load held still) "
        f"reaches 63 % in {shift['tau_63_s'] * 1e3:.1f} ms (the force lag the margins use) and "
        f"settles within 1 bar in {shift['settle_s'] * 1e3:.1f} ms.",
        "",
        "| FSA period | margins with the hold as ZOH: GM dB / PM deg | as a delay T/2: GM dB "
        "/ PM deg | loop stable | period >= shift settling | P_used falls with W4 (rank "
        "rule) | largest rise of P_used between neighbouring W4 | claim 5's rule (energy "
        "falls, error rises) | P_used kW / e_mse mm^2 over W4 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for p in study["periods"]:
        m = p["margins"]
        shape = energy_shape(p["runs"])
        cells = ", ".join(
            f"{r['w4']:g}: {r['p_used_kw']:.2f} / {r['e_mse_mm2']:.2f}" for r in p["runs"]
        )
        lines.append(
            f"| {p['fsa_period_s'] * 1e3:g} ms | {m['zoh_gain_margin_db']:+.1f} / "
            f"{m['zoh_phase_margin_deg']:+.1f} | {m['delay_gain_margin_db']:+.1f} / "
            f"{m['delay_phase_margin_deg']:+.1f} | {'yes' if m['stable'] else '**no**'} | "
            f"{'yes' if p['respects_settling'] else 'no'} | "
            f"{'yes' if shape['falls'] else 'no'} | {shape['largest_rise_kw']:.2f} kW | "
            f"{'yes' if shape['claim5'] else 'no'} | {cells} |"
        )
    return lines


def _ratio(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f}x"


def fair_sentence(name: str, study: dict, target: float) -> str:
    """One quotable sentence: MPC against the best PID+FSA the actuator allows."""
    fair = study["fair"]
    pid = fair["pid"]
    if pid is None:
        return (
            f"On the {_MODELS[name]}, no PID+FSA run at an FSA period the actuator allows "
            f"(at least {study['shift']['settle_s'] * 1e3:.0f} ms) reaches e_mse <= {target:g} "
            "mm^2, so there is no fair baseline at the common error."
        )
    return (
        f"On the {_MODELS[name]}, against the best PID+FSA the actuator allows (FSA period "
        f"at least the {study['shift']['settle_s'] * 1e3:.0f} ms shift settling time; best: "
        f"{fair['pid_period_s'] * 1e3:g} ms, W4 = {pid['value']:g}, {pid['p_used_kw']:.2f} kW "
        f"at {pid['e_mse_mm2']:.2f} mm^2), MPC1 and MPC2 use {_ratio(fair['ratios']['mpc1'])} "
        f"and {_ratio(fair['ratios']['mpc2'])} less energy, each read as its least energy "
        f"with e_mse <= {target:g} mm^2."
    )


def baseline_lines(baseline: dict, paper_setting: str, target: float) -> list[str]:
    """The section: margins and runs per period on both models, then the ratios."""
    lines = [
        "## A fair baseline: PID+FSA over the FSA period",
        "",
        "The FSA picks a level every FSA period and holds it: a zero-order hold on the PID's "
        "force demand, which costs the loop about the phase of a delay of half the period. "
        "The margins below are Fig. 4c's loop (python-control) times that hold, once as the "
        "exact ZOH response (1 - exp(-sT)) / (sT) and once as a delay T/2 (5th-order Pade), "
        "with the force lag measured from the model's own shift. The paper chose its 50 ms "
        "for the actuator's allowed shifting time, so a period is allowed when the model's "
        "shift settles within it. Runs: hydraulic plant, the 38 s trajectory, "
        "`data/fsa_period.csv` (margins: `data/fsa_period_margins.csv`). Energy trends count "
        "only the runs that still track (claim 5's rule; W4 = 800 never shifts and loses the "
        "load).",
        "",
    ]
    for name, study in baseline.items():
        lines += _margins_lines(name, study) + [""]
    lines += [
        "**Which ratio holds under which baseline.** "
        + paper_setting
        + " "
        + " ".join(fair_sentence(name, study, target) for name, study in baseline.items()),
        "",
    ]
    return lines
