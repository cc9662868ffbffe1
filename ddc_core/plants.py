"""Plants: the load driven by the DDC, as an ideal force, a force lag or the full hydraulic model.

All plants share one interface (:class:`Plant`): ``reset`` puts the load at rest,
``advance(level, n_steps)`` applies a level for ``n_steps`` integration steps and
``state``/``ledger`` tell where the load is and what energy flowed. The inner loops are
the numba kernels of :mod:`ddc_core.plant_kernels` (how each plant integrates is told
there), which the fused PID loop calls too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import DEFAULT_TAU_F_S, SystemConfig
from .levels import ForceLevels, chamber_volume
from .plant_kernels import (
    _B,
    _BETA,
    _H,
    _K,
    _KT,
    _KV,
    _L0,
    _LIMIT,
    _M,
    _PT,
    _SETTLE,
    _TAUF,
    _TSW,
    _VD,
    SHIFT_SETTLE_PA,
    advance_hydraulic,
    advance_ideal,
    ledger_size,
)

__all__ = ["Plant", "PlantState", "zoh_matrices"]


@dataclass(frozen=True)
class PlantState:
    """Where the load is: position, velocity and chamber pressures (SI)."""

    x_m: float
    v_m_s: float
    pressures_pa: np.ndarray
    level: int


class Plant:
    """The load plus cylinder, ideal, lag or hydraulic, stepped by :func:`advance_hydraulic`.

    Parameters
    ----------
    system : SystemConfig
        The load and cylinder.
    kind : {"ideal", "hydraulic", "lag"}
        Plant model.
    step_s : float
        Integration step h.
    tau_f_s : float
        Force lag tau_f of eq. 20 (lag plant only).
    """

    def __init__(
        self, system: SystemConfig, kind: str, step_s: float, tau_f_s: float = DEFAULT_TAU_F_S
    ):
        self.system = system
        self.kind = kind
        self.kernel = advance_hydraulic if kind == "hydraulic" else advance_ideal
        self.levels = ForceLevels.from_system(system)
        self.step_s = step_s
        self.areas = np.asarray(system.chamber_areas_m2, dtype=float)
        self.dirs = np.asarray(system.chamber_directions, dtype=float)
        self.line_p = np.asarray(system.line_pressures_pa, dtype=float)
        self.level_p = np.ascontiguousarray(self.levels.pressures_pa, dtype=float)
        self.level_lines = np.ascontiguousarray(self.levels.lines, dtype=np.int64)
        self.sc = np.zeros(14)
        self.sc[[_M, _B, _K, _BETA, _VD, _L0, _KV, _PT, _TSW, _H, _LIMIT, _KT, _SETTLE]] = [
            system.mass_kg,
            system.damping_ns_per_m,
            system.stiffness_n_per_m,
            system.bulk_modulus_pa,
            system.dead_volume_m3,
            system.half_length_m,
            system.valve_kv,
            system.laminar_transition_pa,
            system.valve_switch_time_s,
            step_s,
            system.stroke_limit_m,
            self.levels.throttle_coefficient(),
            SHIFT_SETTLE_PA,
        ]
        if kind == "lag":  # runs through advance_ideal, which hands over to advance_lag
            self.sc[_TAUF] = tau_f_s
        self.ad, self.bd = zoh_matrices(system, step_s)
        self.n_chambers = len(self.areas)
        self.n_lines = len(self.line_p)

    def reset(self, level: int, x_m: float = 0.0, v_m_s: float = 0.0) -> None:
        """Put the load at (x, v) with 1-based ``level`` applied and its chambers settled."""
        idx = level - 1
        self.s = np.concatenate([[x_m, v_m_s], self.level_p[idx]])
        self.u = np.zeros((self.n_chambers, self.n_lines))
        self.u[np.arange(self.n_chambers), self.level_lines[idx]] = 1.0
        self.shifting = np.zeros(self.n_chambers, dtype=np.bool_)
        self.current = np.array([idx, 0, 0, 0], dtype=np.int64)
        self.ledger = np.zeros(ledger_size(self.n_lines))
        self.initial_fluid_energy_j = self.fluid_energy_j()
        self.initial_mechanical_energy_j = self.mechanical_energy_j()

    def advance(
        self,
        level: int,
        n_steps: int,
        rec: np.ndarray,
        rec_levels: np.ndarray,
        rec_pos: int,
        stride: int,
    ) -> int:
        """Apply 1-based ``level`` for ``n_steps`` steps; see :func:`advance_hydraulic`."""
        return self.kernel(
            self.s,
            self.u,
            self.shifting,
            self.current,
            self.ledger,
            level - 1,
            n_steps,
            stride,
            rec,
            rec_levels,
            rec_pos,
            *self.kernel_params(),
        )

    @property
    def steps(self) -> int:
        """Integration steps taken since :meth:`reset`."""
        return int(self.current[2])

    @property
    def shifts(self) -> int:
        """Level changes so far."""
        return int(self.current[1])

    @property
    def valve_actions(self) -> int:
        """Valve open/close actions so far."""
        return int(self.current[3])

    def take_over_counters(self, old: Plant) -> None:
        """Continue ``old``'s energy ledger, shift and valve counts (a plant swapped live)."""
        self.ledger[:] = old.ledger
        self.current[1] = old.current[1]
        self.current[3] = old.current[3]

    def kernel_params(self) -> tuple:
        """The constant arrays the kernels take after the state arguments."""
        return (
            self.sc,
            self.ad,
            self.bd,
            self.areas,
            self.dirs,
            self.line_p,
            self.level_p,
            self.level_lines,
        )

    @property
    def state(self) -> PlantState:
        """The present state."""
        n = self.n_chambers
        return PlantState(
            float(self.s[0]), float(self.s[1]), self.s[2 : 2 + n].copy(), int(self.current[0]) + 1
        )

    def fluid_energy_j(self) -> float:
        """Stored compression energy sum V_i p_i^2 / (2 beta)."""
        vol = chamber_volume.py_func(
            self.system.dead_volume_m3,
            self.system.half_length_m,
            self.areas,
            self.dirs,
            float(self.s[0]),
        )
        p = self.s[2 : 2 + self.n_chambers]
        return float(np.sum(vol * p**2) / (2 * self.system.bulk_modulus_pa))

    def mechanical_energy_j(self) -> float:
        """Kinetic plus spring energy of the load."""
        x, v = self.s[0], self.s[1]
        return float(0.5 * self.system.mass_kg * v**2 + 0.5 * self.system.stiffness_n_per_m * x**2)


def zoh_matrices(system: SystemConfig, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (A, B) of eq. 9-10 for the step ``step_s``."""
    m, b, k = system.mass_kg, system.damping_ns_per_m, system.stiffness_n_per_m
    ac = np.array([[0.0, 1.0], [-k / m, -b / m]])
    bc = np.array([0.0, 1.0 / m])
    block = np.zeros((3, 3))
    block[:2, :2] = ac * step_s
    block[:2, 2] = bc * step_s
    full = _small_expm(block)
    return np.ascontiguousarray(full[:2, :2]), np.ascontiguousarray(full[:2, 2])


def _small_expm(a: np.ndarray) -> np.ndarray:
    """exp(a) of a small matrix: Taylor series after scaling to norm <= 1/4, then squaring.

    Plain numpy on purpose: ``scipy.linalg.expm`` went through a threaded BLAS that took
    several milliseconds per call on a loaded machine (more than a whole 38 s ideal run).
    """
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    scaled = a / 2.0**squarings
    term = np.eye(len(a))
    total = term.copy()
    for n in range(1, 18):  # the 18th term is below 0.25^18 / 18! ~ 1e-27
        term = term @ scaled / n
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total
