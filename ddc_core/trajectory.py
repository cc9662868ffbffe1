"""Position references: chains of 5th-order moves and holds (eq. 22-23), or samples."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .config import TrajectoryConfig

__all__ = ["Trajectory", "quintic_blend", "read_trajectory_csv"]


def quintic_blend(tau):
    """The rest-to-rest quintic 0 -> 1 over ``tau`` in [0, 1] (eq. 23): zero velocity and
    acceleration at both ends."""
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


class Trajectory:
    """A reference x_ref(t), v_ref(t), vectorised over time.

    Built from a :class:`TrajectoryConfig`: segments are rest-to-rest quintic moves
    (eq. 23; a segment whose target equals the previous position is a hold); samples are
    interpolated by a shape-preserving cubic (PCHIP). After its end the reference holds.
    """

    def __init__(self, config: TrajectoryConfig):
        self.config = config
        if config.samples is not None:
            from scipy.interpolate import PchipInterpolator

            t, x = np.asarray(config.samples, dtype=float).T
            self._spline = PchipInterpolator(t, x, extrapolate=False)
            self._dspline = self._spline.derivative()
            self.duration_s = float(t[-1])
            self._end_x = float(x[-1])
        else:
            segments = config.resolved_segments()
            durations = np.array([s.duration_s for s in segments])
            self._t0 = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
            self._dur = durations
            self._x1 = np.array([s.target_m for s in segments])
            self._x0 = np.concatenate([[config.start_m], self._x1[:-1]])
            self.duration_s = float(durations.sum())
            self._spline = None
            self._end_x = float(self._x1[-1])

    def sample(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Reference position (m) and velocity (m/s) at times ``t_s`` (s)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if self._spline is not None:
            inside = t <= self.duration_s
            x = np.where(inside, self._spline(np.clip(t, 0, self.duration_s)), self._end_x)
            v = np.where(inside, self._dspline(np.clip(t, 0, self.duration_s)), 0.0)
            return x, v
        k = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self._t0) - 1)
        tau = np.clip((t - self._t0[k]) / self._dur[k], 0.0, 1.0)
        dx = self._x1[k] - self._x0[k]
        x = self._x0[k] + dx * quintic_blend(tau)
        v = dx / self._dur[k] * 30 * tau**2 * (1 - tau) ** 2
        return x, v


def read_trajectory_csv(path: str | Path, max_velocity_m_s: float = 0.5) -> TrajectoryConfig:
    """Read a CSV of (t_s, x_m) rows, with or without a header, as a trajectory config."""
    rows = []
    with open(path, newline="") as handle:
        for line_no, row in enumerate(csv.reader(handle), start=1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                rows.append((float(row[0]), float(row[1])))
            except (ValueError, IndexError):
                if rows or line_no > 1:
                    raise ValueError(
                        f"trajectory: {path}:{line_no}: expected 't_s,x_m' numbers, got {row}")
    return TrajectoryConfig(samples=rows, max_velocity_m_s=max_velocity_m_s)

