"""Report figures for the reproduction: studies (Fig. 6-8) and the Pareto fronts."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..sweeps import pareto_front  # noqa: E402
from .studies import Study  # noqa: E402

__all__ = ["plot_study_pair", "plot_pareto"]


def _panel(ax, study: Study, rows: list[dict]) -> None:
    x = [r["value"] for r in rows]
    if study.log_x:
        x = [max(v, min(w for w in x if w > 0) / 10) for v in x]  # W1 = 0 drawn a decade below
        ax.set_xscale("log")
    ax.plot(x, [r["e_mse_mm2"] for r in rows], "o-", color="tab:blue")
    ax.set_xlabel(f"{study.parameter} [{study.unit}]" if study.unit else study.parameter)
    ax.set_ylabel("e_mse [mm^2]", color="tab:blue")
    twin = ax.twinx()
    twin.plot(x, [r["p_used_kw"] for r in rows], "s--", color="tab:red")
    twin.set_ylabel("P_used [kW]", color="tab:red")
    ax.set_title(study.title, fontsize=9)
    ax.grid(alpha=0.3)


def plot_study_pair(studies: list[Study], rows: dict[str, list[dict]], path: Path) -> Path:
    """One PNG with a panel per study (e.g. Fig. 6a and 6b side by side)."""
    fig, axes = plt.subplots(1, len(studies), figsize=(5.5 * len(studies), 4), squeeze=False)
    for ax, study in zip(axes[0], studies, strict=False):
        _panel(ax, study, rows[study.key])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pareto(series: dict[str, list[dict]], path: Path) -> Path:
    """Energy against error of every run per controller, with each Pareto front drawn."""
    fig, ax = plt.subplots(figsize=(7, 5))
    colors = ["tab:blue", "tab:green", "tab:red"]
    for (label, rows), color in zip(series.items(), colors, strict=False):
        points = [(r["p_used_kw"], r["e_mse_mm2"]) for r in rows]
        ax.scatter(
            [p[1] for p in points], [p[0] for p in points], color=color, alpha=0.5, label=label
        )
        front = sorted((points[i] for i in pareto_front(points)), key=lambda p: p[1])
        ax.plot([p[1] for p in front], [p[0] for p in front], color=color)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("e_mse [mm^2]")
    ax.set_ylabel("P_used [kW]")
    ax.set_title("Energy against error, hydraulic plant (lines: Pareto fronts)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
