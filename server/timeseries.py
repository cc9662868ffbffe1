"""A stored time series streamed as CSV or JSON, in chunks, optionally decimated.

The npz blob holds one compressed column per series; rows are written ``CHUNK_ROWS`` at
a time, so the text of a 600 s run at 1000 Hz is never built whole in memory. The
generators are synchronous: Starlette runs each step in its thread pool, so a large
series never blocks the event loop.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator

import numpy as np

from ddc_core import SimulationResult

__all__ = ["StoredSeries", "CHUNK_ROWS"]

CHUNK_ROWS = 20_000


class StoredSeries:
    """The columns of a stored series, every ``every``-th row (the first and, so the end
    is kept, always the last)."""

    def __init__(self, blob: bytes, every: int = 1):
        series = SimulationResult.timeseries_from_npz_bytes(blob)
        rows = len(next(iter(series.values()))) if series else 0
        index = np.arange(0, rows, every)
        if rows and index[-1] != rows - 1:
            index = np.append(index, rows - 1)
        self.columns = list(series)
        self._data = {k: v[index] for k, v in series.items()}
        self.rows = len(index)

    def csv_chunks(self) -> Iterator[str]:
        """A header line, then the rows as CSV, ``CHUNK_ROWS`` per chunk."""
        yield ",".join(self.columns) + "\n"
        for start in range(0, self.rows, CHUNK_ROWS):
            block = np.column_stack([self._data[c][start:start + CHUNK_ROWS]
                                     for c in self.columns])
            out = io.StringIO()
            np.savetxt(out, block, delimiter=",", fmt="%.9g")
            yield out.getvalue()

    def json_chunks(self, run_id: str) -> Iterator[str]:
        """``{"run_id", "columns", "data": {column: [...]}}`` as text, in chunks."""
        yield (f'{{"run_id": {json.dumps(run_id)}, "columns": {json.dumps(self.columns)}, '
               f'"data": {{')
        for n, column in enumerate(self.columns):
            yield ("" if n == 0 else ", ") + json.dumps(column) + ": ["
            values = self._data[column]
            for start in range(0, self.rows, CHUNK_ROWS):
                block = values[start:start + CHUNK_ROWS]
                if np.isfinite(block).all():
                    part = ", ".join(map(repr, block.tolist()))
                else:  # JSON has no NaN: such a value is null
                    part = ", ".join("null" if not np.isfinite(v) else repr(v)
                                     for v in block.tolist())
                yield ("" if start == 0 else ", ") + part
            yield "]"
        yield "}}"
