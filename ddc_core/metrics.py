"""Run metrics: tracking error (eq. 24), power and energy (eq. 25), shifts, timing."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .plant_kernels import (
    LEDGER_DAMPER_LOSS,
    LEDGER_LINES,
    LEDGER_MOTION_LOSS,
    LEDGER_PISTON_WORK,
    LEDGER_SHIFT_LOSS,
)
from .plants import Plant
from .units import J_PER_KJ, MM_PER_M

__all__ = ["Metrics", "EnergyBreakdown", "ErrorStats", "compute_metrics", "HEADLINE_METRICS"]

#: The figures a run is first judged by (tables, sweep rows, summaries).
HEADLINE_METRICS = ("e_mse_mm2", "e_rms_mm", "e_max_mm", "p_used_kw", "e_used_kj", "n_shift")


class EnergyBreakdown(BaseModel):
    """Where the energy went, in kJ. ``residual_kj`` is what the balance leaves over.

    Balance: net line energy = piston work + valve loss + change of stored fluid energy
    + residual. Piston work goes into the load: change of its mechanical energy plus
    damper loss.
    """

    model_config = ConfigDict(frozen=True)

    line_drawn_kj: list[float] = Field(
        description="Per line, drawn netted over its open valves at each step: oil passing "
        "between two chambers through a shared line counts neither as drawn nor returned."
    )
    line_returned_kj: list[float]
    drawn_kj: float
    returned_kj: float
    valve_line_drawn_kj: list[float] | None = Field(
        None, description="Per line, drawn summed per valve (each valve's flow on its own)."
    )
    valve_line_returned_kj: list[float] | None = None
    net_kj: float
    piston_work_kj: float
    damper_loss_kj: float
    mechanical_energy_change_kj: float
    valve_loss_kj: float
    shift_loss_kj: float = Field(description="Valve loss while a chamber equalises after a shift.")
    motion_loss_kj: float = Field(description="Throttling loss of the flow that motion needs.")
    fluid_energy_change_kj: float
    residual_kj: float
    residual_fraction_of_drawn: float


class Metrics(BaseModel):
    """Everything a run is judged by. Error in mm, power in kW, energy in kJ."""

    model_config = ConfigDict(frozen=True)

    simulated_s: float
    e_mse_mm2: float = Field(description="Mean squared error, eq. 24 (Tab. 3's 'e_rms').")
    e_rms_mm: float
    e_max_mm: float
    p_used_kw: float = Field(description="Net hydraulic power from the lines, eq. 25.")
    e_used_kj: float = Field(description="Net hydraulic energy from the lines.")
    n_shift: int = Field(description="Level changes.")
    valve_switchings: int = Field(description="Valve open/close actions.")
    energy: EnergyBreakdown
    controller_steps: int
    controller_time_median_s: float | None
    controller_time_p99_s: float | None
    controller_time_max_s: float | None
    wall_time_s: float
    real_time_factor: float = Field(description="Simulated seconds per wall second.")
    controller: dict = Field(default_factory=dict, description="Controller-specific counters.")


class ErrorStats:
    """Running sums of the tracking error samples (eq. 24), fed block by block."""

    def __init__(self) -> None:
        self.count = 0
        self.sum_sq_mm2 = 0.0
        self.max_abs_mm = 0.0

    def add(self, error_m: np.ndarray) -> None:
        """Take more error samples (m)."""
        if error_m.size:
            err_mm = np.asarray(error_m) * MM_PER_M
            self.count += err_mm.size
            self.sum_sq_mm2 += float(np.sum(err_mm**2))
            self.max_abs_mm = max(self.max_abs_mm, float(np.max(np.abs(err_mm))))

    def plus(self, error_m: np.ndarray) -> ErrorStats:
        """A copy that has taken ``error_m`` too (this one stays as it is)."""
        both = ErrorStats()
        both.count, both.sum_sq_mm2, both.max_abs_mm = (
            self.count,
            self.sum_sq_mm2,
            self.max_abs_mm,
        )
        both.add(error_m)
        return both

    @property
    def mse_mm2(self) -> float:
        """Mean squared error so far, 0 before any sample."""
        return self.sum_sq_mm2 / self.count if self.count else 0.0


def compute_metrics(
    plant: Plant,
    errors: ErrorStats,
    simulated_s: float,
    controller_steps: int,
    step_times_s,
    wall_time_s: float,
    controller_stats: dict,
) -> Metrics:
    """Build :class:`Metrics` from the error sums, the plant ledger and the timings."""
    m = plant.n_lines
    led = plant.ledger
    drawn = led[LEDGER_LINES : LEDGER_LINES + m]
    returned = led[LEDGER_LINES + m : LEDGER_LINES + 2 * m]
    valve_drawn = led[LEDGER_LINES + 2 * m : LEDGER_LINES + 3 * m]
    valve_returned = led[LEDGER_LINES + 3 * m : LEDGER_LINES + 4 * m]
    net = float(drawn.sum() - returned.sum())
    valve = led[LEDGER_SHIFT_LOSS] + led[LEDGER_MOTION_LOSS]
    fluid = plant.fluid_energy_j() - plant.initial_fluid_energy_j
    mech = plant.mechanical_energy_j() - plant.initial_mechanical_energy_j
    residual = net - (led[LEDGER_PISTON_WORK] + valve + fluid)
    kj = 1 / J_PER_KJ
    energy = EnergyBreakdown(
        line_drawn_kj=(drawn * kj).tolist(),
        line_returned_kj=(returned * kj).tolist(),
        drawn_kj=float(drawn.sum()) * kj,
        returned_kj=float(returned.sum()) * kj,
        valve_line_drawn_kj=(valve_drawn * kj).tolist(),
        valve_line_returned_kj=(valve_returned * kj).tolist(),
        net_kj=net * kj,
        piston_work_kj=led[LEDGER_PISTON_WORK] * kj,
        damper_loss_kj=led[LEDGER_DAMPER_LOSS] * kj,
        mechanical_energy_change_kj=mech * kj,
        valve_loss_kj=valve * kj,
        shift_loss_kj=led[LEDGER_SHIFT_LOSS] * kj,
        motion_loss_kj=led[LEDGER_MOTION_LOSS] * kj,
        fluid_energy_change_kj=fluid * kj,
        residual_kj=residual * kj,
        residual_fraction_of_drawn=float(abs(residual) / max(drawn.sum(), 1e-12)),
    )
    mse = errors.mse_mm2
    times = np.asarray(step_times_s, dtype=float)
    has_times = times.size > 0
    return Metrics(
        simulated_s=simulated_s,
        e_mse_mm2=mse,
        e_rms_mm=float(np.sqrt(mse)),
        e_max_mm=errors.max_abs_mm,
        p_used_kw=net / max(simulated_s, 1e-12) * kj,
        e_used_kj=net * kj,
        n_shift=plant.shifts,
        valve_switchings=plant.valve_actions,
        energy=energy,
        controller_steps=controller_steps,
        controller_time_median_s=float(np.median(times)) if has_times else None,
        controller_time_p99_s=float(np.percentile(times, 99)) if has_times else None,
        controller_time_max_s=float(times.max()) if has_times else None,
        wall_time_s=wall_time_s,
        real_time_factor=simulated_s / max(wall_time_s, 1e-12),
        controller=controller_stats,
    )
