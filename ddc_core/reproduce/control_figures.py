"""Fig. 3 and Fig. 4 of the paper with python-control: the load, the force lag, the PID.

* Fig. 3: G_p(s) = 1 / (M s^2 + B s + K) (eq. 18), Bode diagram and step response.
* Fig. 4: (a) the normalised load with the force lag, K G_p G_f with
  G_f = 1 / (tau_f s + 1) (eq. 20); (b) the PID G_c = Kc (Kp + Ki/s + Kd s/(tau_d s + 1))
  (eq. 19, read as the usual PID); (c) the open loop L = G_c G_f G_p with its gain and
  phase margins; (d) the closed-loop position step T = L / (1 + L).
"""

from __future__ import annotations

import csv
from pathlib import Path

import control
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..config import PidFsaConfig, SystemConfig  # noqa: E402
from ..units import MS_PER_S  # noqa: E402

__all__ = ["transfer_functions", "loop_margins", "write_control_figures", "bode", "OMEGA_RAD_S"]

OMEGA_RAD_S = np.logspace(-1, 3, 400)


def transfer_functions(
    system: SystemConfig, pid: PidFsaConfig, tau_f_s: float
) -> dict[str, control.TransferFunction]:
    """G_p (eq. 18), the normalised K G_p G_f (Fig. 4a), G_c (eq. 19), L and T."""
    s = control.tf("s")
    plant = 1 / (system.mass_kg * s**2 + system.damping_ns_per_m * s + system.stiffness_n_per_m)
    lag = 1 / (tau_f_s * s + 1)
    pid_tf = pid.kc * (pid.kp + pid.ki / s + pid.kd * s / (pid.tau_d_s * s + 1))
    loop = control.minreal(pid_tf * lag * plant, verbose=False)
    return {
        "G_p": plant,
        "K G_p G_f": system.stiffness_n_per_m * plant * lag,
        "G_c": pid_tf,
        "L": loop,
        "T": control.feedback(loop, 1),
    }


def loop_margins(loop: control.TransferFunction) -> dict[str, float]:
    """Gain margin (dB), phase margin (deg) and their crossover frequencies (rad/s)."""
    gm, pm, w_pc, w_gc = control.margin(loop)
    return {
        "gain_margin_db": float(20 * np.log10(gm)),
        "phase_margin_deg": float(pm),
        "phase_crossover_rad_s": float(w_pc),
        "gain_crossover_rad_s": float(w_gc),
    }


def bode(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude (dB) and unwrapped phase (deg) over :data:`OMEGA_RAD_S`."""
    response = control.frequency_response(tf, OMEGA_RAD_S)
    mag, phase = np.squeeze(response.magnitude), np.squeeze(response.phase)
    return 20 * np.log10(mag), np.degrees(np.unwrap(phase))


def _write_rows(path: Path, header: list[str], columns: list[np.ndarray]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(zip(*(np.asarray(c).tolist() for c in columns), strict=True))


def _step_axes(ax, t, y, ylabel: str, title: str) -> None:
    """A step response on ``ax``."""
    ax.plot(t, y)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)


def _save(fig, path) -> None:
    """Write ``fig`` as a PNG and free it."""
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _bode_axes(fig, grid, row: int, tf, title: str):
    mag, phase = bode(tf)
    ax_m, ax_p = fig.add_subplot(grid[row, 0]), fig.add_subplot(grid[row, 1])
    ax_m.semilogx(OMEGA_RAD_S, mag)
    ax_p.semilogx(OMEGA_RAD_S, phase)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_m.set_title(title, fontsize=9)
    for ax in (ax_m, ax_p):
        ax.grid(alpha=0.3, which="both")
        ax.set_xlabel("omega [rad/s]")
    return mag, phase


def write_control_figures(
    out: Path, system: SystemConfig, pid: PidFsaConfig, tau_f_s: float
) -> dict:
    """Write fig3.png, fig4.png and their CSV (Bode, steps, margins) under ``out``.

    Returns the margins of the open loop and the step characteristics of G_p and T.
    """
    tfs = transfer_functions(system, pid, tau_f_s)
    data = out / "data"
    t_load = np.linspace(0, 30, 1500)
    t_closed = np.linspace(0, 5, 1000)
    _, y_load = control.step_response(tfs["G_p"], t_load)
    _, y_closed = control.step_response(tfs["T"], t_closed)
    margins = loop_margins(tfs["L"])
    responses = {name: bode(tf) for name, tf in tfs.items() if name != "T"}
    _write_rows(
        data / "fig3_fig4_bode.csv",
        ["omega_rad_s"] + [f"{n} {q}" for n in responses for q in ("mag_db", "phase_deg")],
        [OMEGA_RAD_S] + [c for pair in responses.values() for c in pair],
    )
    _write_rows(data / "fig3_step.csv", ["t_s", "x_m_per_n"], [t_load, y_load])
    _write_rows(data / "fig4d_step.csv", ["t_s", "x_over_x_ref"], [t_closed, y_closed])
    _write_rows(data / "fig4_margins.csv", list(margins), [np.array([v]) for v in margins.values()])

    fig = plt.figure(figsize=(11, 7))
    grid = fig.add_gridspec(2, 2)
    _bode_axes(fig, grid, 0, tfs["G_p"], "Fig. 3: G_p = 1 / (M s^2 + B s + K), Bode")
    _step_axes(
        fig.add_subplot(grid[1, :]),
        t_load,
        y_load * 1e6,
        "x per unit force step [um/N]",
        "Fig. 3: step response of G_p",
    )
    _save(fig, out / "fig3.png")

    fig = plt.figure(figsize=(11, 13))
    grid = fig.add_gridspec(4, 2)
    _bode_axes(
        fig,
        grid,
        0,
        tfs["K G_p G_f"],
        f"Fig. 4a: K G_p G_f, force lag tau_f = {tau_f_s * MS_PER_S:g} ms",
    )
    _bode_axes(fig, grid, 1, tfs["G_c"], "Fig. 4b: PID G_c (eq. 19, Tab. 2)")
    _bode_axes(
        fig,
        grid,
        2,
        tfs["L"],
        f"Fig. 4c: open loop G_c G_f G_p: gain margin "
        f"{margins['gain_margin_db']:.1f} dB at {margins['phase_crossover_rad_s']:.1f} "
        f"rad/s, phase margin {margins['phase_margin_deg']:.1f} deg at "
        f"{margins['gain_crossover_rad_s']:.1f} rad/s",
    )
    _step_axes(
        fig.add_subplot(grid[3, :]),
        t_closed,
        y_closed,
        "x / x_ref",
        "Fig. 4d: closed-loop position step",
    )
    _save(fig, out / "fig4.png")
    info_load = control.step_info(tfs["G_p"])
    info_closed = control.step_info(tfs["T"])
    return {
        "tau_f_s": tau_f_s,
        "margins": margins,
        "load_step": {
            "overshoot_pct": float(info_load["Overshoot"]),
            "settling_time_s": float(info_load["SettlingTime"]),
            "peak_time_s": float(info_load["PeakTime"]),
        },
        "closed_step": {
            "overshoot_pct": float(info_closed["Overshoot"]),
            "settling_time_s": float(info_closed["SettlingTime"]),
            "rise_time_s": float(info_closed["RiseTime"]),
        },
    }
