"""The outcome of a run: status, metrics and time series, with CSV/JSON/NPZ forms."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .config import SimulationConfig
from .metrics import Metrics

__all__ = ["SimulationResult", "Status"]

Status = Literal["completed", "stroke_exceeded", "cancelled"]


@dataclass
class SimulationResult:
    """A run's config, how it ended, its :class:`Metrics` and its time series.

    ``timeseries`` maps column names (units in the name) to equal-length arrays at the
    config's output rate: ``t_s, x_ref_m, x_m, v_m_s, level, force_n, p1_pa.., power1_w..``
    (net power drawn from each line, averaged over each output interval) and ``power_w``.
    """

    config: SimulationConfig
    status: Status
    message: str
    metrics: Metrics
    timeseries: dict[str, np.ndarray] = field(repr=False)

    @property
    def ok(self) -> bool:
        """True when the run covered its whole duration inside the stroke."""
        return self.status == "completed"

    def summary(self) -> dict:
        """Status, message and metrics as plain JSON-ready data."""
        return {"status": self.status, "message": self.message,
                "metrics": self.metrics.model_dump(mode="json")}

    def to_json(self, timeseries: bool = True) -> str:
        """The whole result as JSON (config, summary and, optionally, the time series)."""
        data = {"config": self.config.model_dump(mode="json"), **self.summary()}
        if timeseries:
            data["timeseries"] = {k: v.tolist() for k, v in self.timeseries.items()}
        return json.dumps(data)

    def timeseries_csv(self) -> str:
        """The time series as CSV text with a header row."""
        names = list(self.timeseries)
        table = np.column_stack([self.timeseries[n] for n in names])
        out = io.StringIO()
        np.savetxt(out, table, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
        return out.getvalue()

    def to_npz_bytes(self) -> bytes:
        """A compact, compressed form of the time series (float32) for storage.

        Each series is stored as the four byte planes of its float32 values (shape
        ``(4, n)``, uint8; the "shuffle" filter of HDF5 and Blosc): slowly varying signals
        then share their high bytes, and deflate packs a 600 s run about 30 % smaller.
        Read it back with :meth:`timeseries_from_npz_bytes`.
        """
        out = io.BytesIO()
        np.savez_compressed(out, **{k: _byte_planes(v) for k, v in self.timeseries.items()})
        return out.getvalue()

    @staticmethod
    def timeseries_from_npz_bytes(blob: bytes) -> dict[str, np.ndarray]:
        """Read back what :meth:`to_npz_bytes` wrote."""
        with np.load(io.BytesIO(blob)) as data:
            return {k: _from_byte_planes(data[k]) for k in data.files}


def _byte_planes(values: np.ndarray) -> np.ndarray:
    """float32 bytes of ``values`` as a (4, n) array, byte ``b`` of every value in row b."""
    return np.ascontiguousarray(
        np.asarray(values, dtype="<f4").reshape(-1).view(np.uint8).reshape(-1, 4).T)


def _from_byte_planes(planes: np.ndarray) -> np.ndarray:
    """The float64 series that :func:`_byte_planes` split up."""
    return np.ascontiguousarray(planes.T).view("<f4").reshape(-1).astype(np.float64)
