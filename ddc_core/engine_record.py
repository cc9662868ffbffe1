"""Recorders of a closed loop: every sample (batch runs) or a sliding window (live).

The engine hands a recorder its samples block by block, each as the rows the plant
kernels write (``x, v, F, p_1..p_n, E_1..E_m``: position, velocity, force, chamber
pressures and the cumulative net energy drawn from each line), with their times,
reference positions and levels, and the wall time of each controller decision.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["Recorder", "FullRecorder", "WindowRecorder", "RecordTable"]

RecordTable = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class Recorder(Protocol):
    """Where a :class:`~ddc_core.engine.ClosedLoop` puts its samples."""

    def reserve(self, rows: int) -> None:
        """A hint: about ``rows`` samples will come (a recorder may ignore it)."""
        ...

    def add(
        self, t_s: np.ndarray, x_ref_m: np.ndarray, rows: np.ndarray, levels: np.ndarray
    ) -> None:
        """Take a block of samples (the first block is the state at the start)."""
        ...

    def add_step_time(self, seconds: float) -> None:
        """Take the wall time of one controller decision."""
        ...

    def step_times(self) -> np.ndarray:
        """The decision times kept, oldest first."""
        ...


class FullRecorder:
    """Keeps every sample and every decision time (a batch run)."""

    def __init__(self) -> None:
        self._count = 0
        self._reserved = 0
        self._table: RecordTable | None = None
        self._times: list[float] = []

    def reserve(self, rows: int) -> None:
        """Make room for ``rows`` samples at once (it grows past them if need be)."""
        self._reserved = max(self._reserved, rows)

    def add(
        self, t_s: np.ndarray, x_ref_m: np.ndarray, rows: np.ndarray, levels: np.ndarray
    ) -> None:
        """Take a block of samples."""
        n0, n1 = self._count, self._count + len(t_s)
        if self._table is None or n1 > len(self._table[0]):
            self._grow(max(n1, self._reserved, 2 * n0), rows.shape[1], levels.dtype)
        assert self._table is not None
        for column, part in zip(self._table, (t_s, x_ref_m, rows, levels), strict=True):
            column[n0:n1] = part
        self._count = n1

    def _grow(self, capacity: int, n_cols: int, level_dtype: np.dtype) -> None:
        table = (
            np.empty(capacity),
            np.empty(capacity),
            np.empty((capacity, n_cols)),
            np.empty(capacity, dtype=level_dtype),
        )
        if self._table is not None:
            for new, old in zip(table, self._table, strict=True):
                new[: self._count] = old[: self._count]
        self._table = table

    def add_step_time(self, seconds: float) -> None:
        """Take the wall time of one controller decision."""
        self._times.append(seconds)

    def step_times(self) -> np.ndarray:
        """Every decision time."""
        return np.asarray(self._times, dtype=float)

    def table(self) -> RecordTable:
        """Times, reference positions, kernel rows and levels of every sample (views)."""
        if self._table is None:
            raise ValueError("table: no samples recorded yet")
        n = self._count
        t, x_ref, rows, levels = self._table
        return t[:n], x_ref[:n], rows[:n], levels[:n]


class WindowRecorder:
    """Keeps the last ``rows`` samples, one per ``period_s``, and ``step_times`` decision
    times (live).

    Parameters
    ----------
    rows : int
        Samples kept.
    n_chambers : int
        Chambers of the system (the kernel rows hold their pressures).
    period_s : float
        Keep a sample when at least this much time passed since the last one kept
        (0: keep every sample).
    step_times : int
        Decision times kept for the mean; the maximum and the last are kept apart.
    """

    def __init__(self, rows: int, n_chambers: int, period_s: float = 0.0, step_times: int = 64):
        if rows < 1:
            raise ValueError(f"rows: must be >= 1, got {rows}")
        self.rows = rows
        self.n_chambers = n_chambers
        self.period_s = period_s
        self.count = 0
        self._data: np.ndarray | None = None
        self._last: tuple[float, float] | None = None
        self._times = np.zeros(step_times)
        self.n_step_times = 0
        self.max_step_time_s = 0.0
        self.last_step_time_s = 0.0

    def reserve(self, rows: int) -> None:
        """The window keeps its own size; nothing to reserve."""

    def add(
        self, t_s: np.ndarray, x_ref_m: np.ndarray, rows: np.ndarray, levels: np.ndarray
    ) -> None:
        """Take a block of samples; the oldest beyond the window are dropped."""
        keep = self._due(t_s)
        t_s, x_ref_m, rows, levels = t_s[keep], x_ref_m[keep], rows[keep], levels[keep]
        if not len(t_s):
            return
        n = self.n_chambers
        energy = rows[:, 3 + n :].sum(axis=1)
        prev_t = np.concatenate([[t_s[0] if self._last is None else self._last[0]], t_s[:-1]])
        prev_e = np.concatenate([[energy[0] if self._last is None else self._last[1]], energy[:-1]])
        dt = t_s - prev_t
        power = np.divide(energy - prev_e, dt, out=np.zeros_like(dt), where=dt > 0)
        block = np.column_stack(
            [t_s, rows[:, 0], x_ref_m, levels, power, energy, rows[:, 3 : 3 + n]]
        )
        if self._data is None:
            self._data = np.zeros((self.rows, block.shape[1]))
        block = block[-self.rows :]
        index = (self.count + np.arange(len(block))) % self.rows
        self._data[index] = block
        self.count += len(block)
        self._last = (float(t_s[-1]), float(energy[-1]))

    def _due(self, t_s: np.ndarray) -> np.ndarray:
        """Indices of the samples at least ``period_s`` after the previous one kept."""
        if self.period_s <= 0.0:
            return np.arange(len(t_s))
        keep = []
        next_t = -np.inf if self._last is None else self._last[0] + self.period_s
        for i, t in enumerate(t_s):
            if t >= next_t - 1e-9:
                keep.append(i)
                next_t = t + self.period_s
        return np.asarray(keep, dtype=np.int64)

    def add_step_time(self, seconds: float) -> None:
        """Take the wall time of one controller decision."""
        self._times[self.n_step_times % len(self._times)] = seconds
        self.n_step_times += 1
        self.last_step_time_s = seconds
        self.max_step_time_s = max(self.max_step_time_s, seconds)

    def step_times(self) -> np.ndarray:
        """The last decision times (order not kept)."""
        return self._times[: min(self.n_step_times, len(self._times))].copy()

    def history(self) -> dict[str, np.ndarray]:
        """The window: ``t_s``, ``x_m``, ``x_ref_m``, ``level``, ``power_w``,
        ``energy_j`` and ``p{i}_pa`` per chamber, oldest first."""
        if self._data is None:
            data = np.zeros((0, 6 + self.n_chambers))
        elif self.count <= self.rows:
            data = self._data[: self.count]
        else:
            start = self.count % self.rows
            data = np.concatenate([self._data[start:], self._data[:start]])
        names = ("t_s", "x_m", "x_ref_m", "level", "power_w", "energy_j")
        out = {name: data[:, k] for k, name in enumerate(names)}
        for i in range(self.n_chambers):
            out[f"p{i + 1}_pa"] = data[:, 6 + i]
        return out
