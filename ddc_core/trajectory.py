"""Position references: chains of 5th-order moves and holds (eq. 22-23), or samples."""

from __future__ import annotations

import csv
import math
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


_MAX_SAMPLES = TrajectoryConfig.model_fields["samples"].metadata[0].max_length


def read_trajectory_csv(
    path: str | Path, max_velocity_m_s: float = 0.5, stroke_limit_m: float | None = None
) -> TrajectoryConfig:
    """Read a CSV of ``t_s,x_m`` rows as a trajectory config.

    Blank lines and lines starting with ``#`` are skipped anywhere. The first other line
    is a header when none of its cells is a number (its names are not checked); every
    other line is a sample of exactly two finite numbers, ``t_s`` starting at 0 and
    strictly ascending. A third column is refused, not ignored.

    Parameters
    ----------
    path : str or Path
        The file.
    max_velocity_m_s : float
        The largest speed between two samples.
    stroke_limit_m : float, optional
        When given, a position beyond it is refused here, naming its line.

    Raises
    ------
    ValueError
        One line, ``FILE:LINE: what is wrong`` (or ``FILE: ...`` for the file as a whole).
    """
    rows: list[tuple[float, float]] = []
    header_seen = False
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            for line_no, row in enumerate(csv.reader(handle), start=1):
                cells = [cell.strip() for cell in row]
                if not any(cells) or cells[0].startswith("#"):
                    continue
                where = f"{path}:{line_no}"
                if not rows and not header_seen and not any(map(_is_number, cells)):
                    header_seen = True
                    _check_width(where, cells, "header")
                    continue
                _check_width(where, cells, "row")
                t, x = _number(where, "t_s", cells[0]), _number(where, "x_m", cells[1])
                _check_sample(where, rows, t, x, max_velocity_m_s, stroke_limit_m)
                rows.append((t, x))
                if len(rows) > _MAX_SAMPLES:
                    raise ValueError(f"{where}: more than {_MAX_SAMPLES} samples")
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{path}: not a readable CSV text file ({exc})") from exc
    if len(rows) < 2:
        raise ValueError(f"{path}: needs at least 2 rows of t_s,x_m, found {len(rows)}")
    return TrajectoryConfig(samples=rows, max_velocity_m_s=max_velocity_m_s)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _check_width(where: str, cells: list[str], what: str) -> None:
    if len(cells) != 2:
        raise ValueError(
            f"{where}: expected 2 columns (t_s,x_m), the {what} has {len(cells)}: {','.join(cells)}"
        )


def _number(where: str, name: str, cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise ValueError(f"{where}: {name} {cell!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {name} {cell!r} is not finite")
    return value


def _check_sample(
    where: str,
    rows: list[tuple[float, float]],
    t: float,
    x: float,
    max_velocity_m_s: float,
    stroke_limit_m: float | None,
) -> None:
    """Refuse sample ``(t, x)`` after ``rows``, naming what is wrong with it."""
    if not rows and t != 0.0:
        raise ValueError(f"{where}: the first t_s must be 0, got {t:g}")
    if stroke_limit_m is not None and abs(x) > stroke_limit_m:
        raise ValueError(f"{where}: x_m {x:g} leaves the stroke (abs(x_m) <= {stroke_limit_m:g} m)")
    if rows:
        t0, x0 = rows[-1]
        if not t > t0:
            raise ValueError(f"{where}: t_s must increase, got {t:g} after {t0:g}")
        speed = abs(x - x0) / (t - t0)
        if speed > max_velocity_m_s:
            raise ValueError(
                f"{where}: speed {speed:.3g} m/s from the row before exceeds "
                f"max_velocity_m_s ({max_velocity_m_s:g} m/s)"
            )
