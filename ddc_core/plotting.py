"""Report figures (matplotlib, Agg backend): one run's position, level, pressures, power."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .results import SimulationResult  # noqa: E402
from .units import BAR_PA, MM_PER_M, W_PER_KW  # noqa: E402

__all__ = ["plot_run"]


def plot_run(result: SimulationResult, path: str | Path) -> Path:
    """Write a four-panel PNG of ``result`` to ``path`` and return the path."""
    ts = result.timeseries
    t = ts["t_s"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    axes[0].plot(t, ts["x_ref_m"] * MM_PER_M, "k--", lw=1, label="reference")
    axes[0].plot(t, ts["x_m"] * MM_PER_M, lw=1, label="position")
    axes[0].set_ylabel("x [mm]")
    axes[0].legend(loc="upper right")
    axes[1].step(t, ts["level"], where="post", lw=0.8)
    axes[1].set_ylabel("force level")
    for name in sorted(k for k in ts if k.startswith("p") and k.endswith("_pa")):
        axes[2].plot(t, ts[name] / BAR_PA, lw=0.8, label=name.removesuffix("_pa"))
    axes[2].set_ylabel("pressure [bar]")
    axes[2].legend(loc="upper right")
    axes[3].plot(t, ts["power_w"] / W_PER_KW, lw=0.6)
    axes[3].set_ylabel("line power [kW]")
    axes[3].set_xlabel("t [s]")
    m = result.metrics
    c = result.config
    axes[0].set_title(
        f"{c.controller.kind} on {c.plant.kind} plant: e_rms {m.e_rms_mm:.2f} mm, "
        f"P_used {m.p_used_kw:.2f} kW, {m.n_shift} shifts"
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
