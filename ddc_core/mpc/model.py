"""The MPC prediction model and cost weights of one controller configuration.

Everything here depends only on the system and the controller config (M, B, K, the
levels, T_s, N, W1, W2, delta), never on the state: it is built once per controller and
shared by every step's :class:`~ddc_core.mpc.problem.MpcProblem`.

Prediction (eq. 9-13): ``s_n = A s_{n-1} + B F(k_n)``, ``s = (x, v)``, with (A, B) the
exact zero-order hold of the load model at T_s. Level ``k_n`` acts over
``(t + (n-1) T_s, t + n T_s]`` and the cost looks at the predicted samples n = 1..N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Mpc1Config, Mpc2Config, SystemConfig
from ..levels import ForceLevels
from ..plants import zoh_matrices

__all__ = ["MpcModel"]


def _matrix_powers(a: np.ndarray, count: int) -> np.ndarray:
    """``A^0 .. A^count`` stacked, shape (count + 1, 2, 2)."""
    powers = np.empty((count + 1, 2, 2))
    powers[0] = np.eye(2)
    for j in range(1, count + 1):
        powers[j] = a @ powers[j - 1]
    return powers


@dataclass
class MpcModel:
    """Constants of MPC1 or MPC2 for one system and one controller config.

    Attributes
    ----------
    kind : {"mpc1", "mpc2"}
    horizon_steps : int
        N = T_H / T_s.
    energy_weight : float
        Factor on shift and throttling energy (J): W1 / T_H (MPC1) or 1 / T_H (MPC2).
    tracking_weight : float
        Factor on ``sum W2 e^2 + edot^2``: 1 / T_H (MPC1) or 0 (MPC2).
    delta_m : float
        MPC2 bound on abs(e_n); 0 for MPC1.
    a, b : ndarray
        ZOH matrices (2, 2) and (2,) of eq. 9-10 at T_s.
    powers : ndarray, shape (N + 1, 2, 2)
        ``A^j``.
    reach : ndarray, shape (N + 1, 4)
        For j future inputs free in [F_min, F_max]: least and largest input part of the
        position (cols 0, 1) and velocity (cols 2, 3) j samples ahead.
    step_response : ndarray, shape (N + 1, 2)
        Position and velocity j samples ahead per newton held constant.
    track_pwp, track_wp, track_w : ndarray
        Cost-to-go bound of the tracking term per remaining length R (see
        :mod:`ddc_core.mpc.exact`): ``P'WP`` (N+1, 2, 2), ``WP`` (N+1, 2N, 2) and ``W``
        (N+1, 2N, 2N), zero padded.
    """

    system: SystemConfig
    config: Mpc1Config | Mpc2Config
    level_table: ForceLevels | None = None  # default: all levels of ``system``
    levels: ForceLevels = field(init=False)
    kind: str = field(init=False)

    def __post_init__(self):
        c, system = self.config, self.system
        self.kind = c.kind
        self.levels = self.level_table if self.level_table else ForceLevels.from_system(system)
        self.forces_n = np.ascontiguousarray(self.levels.forces_n, dtype=float)
        self.sample_time_s = float(c.sample_time_s)
        self.horizon_steps = c.horizon_steps
        self.horizon_s = self.horizon_steps * self.sample_time_s
        self.throttle_coefficient = self.levels.throttle_coefficient()
        # Volumes are affine in x, so the shift table is too: S(x) = S(0) + x (S(1) - S(0)).
        self.shift_table_at_zero = self.levels.shift_loss_table(0.0)
        self.shift_table_slope = self.levels.shift_loss_table(1.0) - self.shift_table_at_zero
        self.a, self.b = zoh_matrices(system, self.sample_time_s)
        self.powers = _matrix_powers(self.a, self.horizon_steps)
        self._build_reach()
        self.w1 = float(getattr(c, "w1", 0.0))
        self.w2 = float(getattr(c, "w2", 0.0))
        self.delta_m = float(getattr(c, "delta_m", 0.0))
        self.set_weights()

    @property
    def level_count(self) -> int:
        """K."""
        return self.levels.count

    def shift_table(self, x_m: float) -> np.ndarray:
        """Shift losses (K, K) in J at position ``x_m``; equals ``shift_loss_table(x_m)``."""
        return self.shift_table_at_zero + x_m * self.shift_table_slope

    def set_weights(
        self, w1: float | None = None, w2: float | None = None, delta_m: float | None = None
    ) -> None:
        """Set W1, W2 (MPC1) or delta (MPC2), keeping the others, and rebuild what
        depends on them. Values are not range-checked here (the config models do that)."""
        th = self.horizon_s
        if self.kind == "mpc1":
            self.w1 = float(self.w1 if w1 is None else w1)
            self.w2 = float(self.w2 if w2 is None else w2)
            self.energy_weight = self.w1 / th
            self.tracking_weight = 1.0 / th
        else:
            self.delta_m = float(self.delta_m if delta_m is None else delta_m)
            self.energy_weight = 1.0 / th
            self.tracking_weight = 0.0
        self._build_tracking_bound()

    def _impulse(self, count: int) -> np.ndarray:
        """``A^i B`` for i = 0..count-1, shape (count, 2)."""
        return np.array([self.powers[i] @ self.b for i in range(count)]).reshape(count, 2)

    def _build_reach(self) -> None:
        n = self.horizon_steps
        f_lo, f_hi = self.forces_n[0], self.forces_n[-1]
        imp = self._impulse(n)
        self.reach = np.zeros((n + 1, 4))
        self.step_response = np.zeros((n + 1, 2))
        for j in range(1, n + 1):
            part = imp[:j]
            lo = np.minimum(part * f_lo, part * f_hi).sum(axis=0)
            hi = np.maximum(part * f_lo, part * f_hi).sum(axis=0)
            self.reach[j] = [lo[0], hi[0], lo[1], hi[1]]
            self.step_response[j] = part.sum(axis=0)

    def _build_tracking_bound(self) -> None:
        """``W_R = Q - Q H (H'QH)^+ H'Q`` per remaining length R, via a QR of Q^1/2 H."""
        n = self.horizon_steps
        self.track_pwp = np.zeros((n + 1, 2, 2))
        self.track_wp = np.zeros((n + 1, 2 * n, 2))
        self.track_w = np.zeros((n + 1, 2 * n, 2 * n))
        if self.kind != "mpc1":
            return
        imp = self._impulse(n) * max(abs(self.forces_n[0]), abs(self.forces_n[-1]))
        for r in range(1, n + 1):
            h = np.zeros((2 * r, r))
            for row in range(r):
                for col in range(row + 1):
                    h[2 * row : 2 * row + 2, col] = imp[row - col]
            p = self.powers[1 : r + 1].reshape(2 * r, 2)
            q_sqrt = np.tile([np.sqrt(self.w2), 1.0], r)
            basis, tri = np.linalg.qr(q_sqrt[:, None] * h)
            keep = np.abs(np.diag(tri)) > 1e-12 * np.abs(tri).max()
            basis = basis[:, keep]
            w = np.diag(q_sqrt**2) - (q_sqrt[:, None] * basis) @ (basis.T * q_sqrt[None, :])
            w = 0.5 * (w + w.T)
            self.track_w[r, : 2 * r, : 2 * r] = w
            self.track_wp[r, : 2 * r] = w @ p
            self.track_pwp[r] = p.T @ w @ p
