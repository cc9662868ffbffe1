"""The discrete force levels of a DDC and the shift losses between them (eq. 2, 15-16).

Levels are numbered 1..K by ascending force, K = lines ** chambers (27 for the paper's
3 chambers on 3 lines). Arrays below are indexed by ``level - 1``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numba
import numpy as np

from .config import SystemConfig

__all__ = ["ForceLevels", "chamber_volume", "chamber_volumes"]


@numba.njit(cache=True, inline="always")
def chamber_volume(dead_volume_m3, half_length_m, area_m2, direction, x_m):
    """Volume of a chamber at piston position ``x_m``: ``V = Vd + A (L0 + d x)``.

    A chamber pushing +x (d = +1) grows as x grows. The plant and FSA kernels call it;
    Python code calls ``chamber_volume.py_func`` (plain numpy, scalars or arrays, nothing
    to compile), so the formula lives here only.
    """
    return dead_volume_m3 + area_m2 * (half_length_m + direction * x_m)


def chamber_volumes(system: SystemConfig, x_m: float) -> np.ndarray:
    """Volumes of all chambers of ``system`` at piston position ``x_m``."""
    areas = np.asarray(system.chamber_areas_m2, dtype=float)
    directions = np.asarray(system.chamber_directions, dtype=float)
    return chamber_volume.py_func(
        system.dead_volume_m3, system.half_length_m, areas, directions, float(x_m)
    )


@dataclass(frozen=True)
class ForceLevels:
    """The K valve combinations of a DDC, ordered by ascending force.

    Attributes
    ----------
    lines : ndarray of int, shape (K, n_chambers)
        Index of the supply line each chamber is connected to, per level.
    pressures_pa : ndarray, shape (K, n_chambers)
        Chamber pressures of each level.
    forces_n : ndarray, shape (K,)
        Force ``sum(d_i A_i p_i)`` of each level.
    """

    system: SystemConfig
    lines: np.ndarray
    pressures_pa: np.ndarray
    forces_n: np.ndarray

    @classmethod
    def from_system(cls, system: SystemConfig) -> ForceLevels:
        """Enumerate and sort all line combinations of ``system``."""
        n_chambers = len(system.chamber_areas_m2)
        n_lines = len(system.line_pressures_pa)
        combos = np.array(
            list(itertools.product(range(n_lines), repeat=n_chambers)), dtype=np.int64
        )
        pressures = np.asarray(system.line_pressures_pa)[combos]
        signed_areas = np.asarray(system.chamber_areas_m2) * np.asarray(system.chamber_directions)
        forces = pressures @ signed_areas
        order = np.argsort(forces, kind="stable")
        return cls(system, combos[order], pressures[order], forces[order])

    @property
    def count(self) -> int:
        """K, the number of levels."""
        return len(self.forces_n)

    def force(self, level: int) -> float:
        """Force of 1-based ``level`` in N."""
        return float(self.forces_n[level - 1])

    def nearest_zero_level(self) -> int:
        """The 1-based level with the least absolute force."""
        return int(np.argmin(np.abs(self.forces_n))) + 1

    def steady_positions_m(self) -> np.ndarray:
        """Rest position F/K of every level (Fig. 2, right)."""
        return self.forces_n / self.system.stiffness_n_per_m

    def shift_loss_table(self, x_m: float) -> np.ndarray:
        """Compression loss of each shift at position ``x_m`` (eq. 15-16), in J.

        Returns
        -------
        ndarray, shape (K, K)
            ``[a, b]`` is ``sum_i 0.5 (p_i(b) - p_i(a))^2 V_i(x) / beta``.
        """
        volumes = chamber_volumes(self.system, x_m)
        dp = self.pressures_pa[None, :, :] - self.pressures_pa[:, None, :]
        return 0.5 * (dp**2 @ volumes) / self.system.bulk_modulus_pa

    def throttle_coefficient(self) -> float:
        """kt = sum_i A_i^3 / kv^2 (eq. 17): steady throttling loss is kt abs(v)^3."""
        areas = np.asarray(self.system.chamber_areas_m2)
        return float(np.sum(areas**3) / self.system.valve_kv**2)
