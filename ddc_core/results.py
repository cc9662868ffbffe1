"""The outcome of a run: status, metrics and time series, with CSV/JSON/NPZ forms."""

from __future__ import annotations

import io
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from .config import SimulationConfig
from .metrics import Metrics
from .status import RunStatus

__all__ = ["SimulationResult", "TimeSeries"]


class TimeSeries(Mapping[str, np.ndarray]):
    """Equal-length named columns (units in the names), readable as a mapping.

    ``series["x_m"]`` gives a column; the series writes itself as CSV
    (:meth:`to_csv`, :meth:`iter_csv_rows`) and as compact NPZ bytes (:meth:`to_npz`,
    read back by :meth:`from_npz`).
    """

    def __init__(self, columns: Mapping[str, np.ndarray]):
        self._columns = {name: np.asarray(values) for name, values in columns.items()}
        lengths = {len(v) for v in self._columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"columns: must have equal lengths, got {sorted(lengths)}")

    def __getitem__(self, name: str) -> np.ndarray:
        return self._columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    def iter_csv_rows(self) -> Iterator[str]:
        """The CSV text line by line (with newlines): the header, then one per sample."""
        names = list(self._columns)
        yield ",".join(names) + "\n"
        if not names:
            return
        table = np.column_stack([self._columns[n] for n in names])
        for start in range(0, len(table), 1000):
            out = io.StringIO()
            np.savetxt(out, table[start : start + 1000], delimiter=",", fmt="%.9g")
            yield out.getvalue()

    def to_csv(self, stream: TextIO) -> None:
        """Write the CSV text (header row, then one row per sample) to ``stream``."""
        for chunk in self.iter_csv_rows():
            stream.write(chunk)

    def to_npz(self) -> bytes:
        """A compact, compressed form (float32) for storage.

        Each series is stored as the four byte planes of its float32 values (shape
        ``(4, n)``, uint8; the "shuffle" filter of HDF5 and Blosc): slowly varying signals
        then share their high bytes, and deflate packs a 600 s run about 30 % smaller.
        """
        out = io.BytesIO()
        planes = {k: _byte_planes(v) for k, v in self._columns.items()}
        np.savez_compressed(out, **planes)  # type: ignore[arg-type]
        return out.getvalue()

    @classmethod
    def from_npz(cls, blob: bytes) -> TimeSeries:
        """Read back what :meth:`to_npz` wrote."""
        with np.load(io.BytesIO(blob)) as data:
            return cls({k: _from_byte_planes(data[k]) for k in data.files})


@dataclass
class SimulationResult:
    """A run's config, how it ended, its :class:`Metrics` and its time series.

    ``timeseries`` maps column names (units in the name) to equal-length arrays at the
    config's output rate: ``t_s, x_ref_m, x_m, v_m_s, level, force_n, p1_pa.., power1_w..``
    (net power drawn from each line, averaged over each output interval) and ``power_w``.
    """

    config: SimulationConfig
    status: RunStatus
    message: str
    metrics: Metrics
    timeseries: TimeSeries = field(repr=False)

    @property
    def ok(self) -> bool:
        """True when the run covered its whole duration inside the stroke."""
        return self.status == RunStatus.COMPLETED

    def summary(self) -> dict:
        """Status, message and metrics as plain JSON-ready data."""
        return {
            "status": str(self.status),
            "message": self.message,
            "metrics": self.metrics.model_dump(mode="json"),
        }

    def timeseries_csv(self) -> str:
        """The time series as CSV text with a header row."""
        out = io.StringIO()
        self.timeseries.to_csv(out)
        return out.getvalue()

    def to_npz_bytes(self) -> bytes:
        """The time series as :meth:`TimeSeries.to_npz` bytes."""
        return self.timeseries.to_npz()

    @staticmethod
    def timeseries_from_npz_bytes(blob: bytes) -> TimeSeries:
        """Read back what :meth:`to_npz_bytes` wrote."""
        return TimeSeries.from_npz(blob)


def _byte_planes(values: np.ndarray) -> np.ndarray:
    """float32 bytes of ``values`` as a (4, n) array, byte ``b`` of every value in row b."""
    return np.ascontiguousarray(
        np.asarray(values, dtype="<f4").reshape(-1).view(np.uint8).reshape(-1, 4).T
    )


def _from_byte_planes(planes: np.ndarray) -> np.ndarray:
    """The float64 series that :func:`_byte_planes` split up."""
    return np.ascontiguousarray(planes.T).view("<f4").reshape(-1).astype(np.float64)
