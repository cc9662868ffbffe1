"""A stored time series streamed as CSV or JSON, in chunks, optionally decimated.

The npz blob holds one compressed column per series (``ddc_core.results.TimeSeries``);
the text is written a block of rows at a time, so that of a 600 s run at 1000 Hz is never
built whole in memory. The generators are synchronous: Starlette runs each step in its
thread pool, so a large series never blocks the event loop.
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np

from ddc_core.results import TimeSeries

__all__ = ["decimated", "json_chunks", "CHUNK_ROWS"]

CHUNK_ROWS = 20_000


def decimated(blob: bytes, every: int = 1) -> TimeSeries:
    """The stored series keeping every ``every``-th row, the first and always the last."""
    series = TimeSeries.from_npz(blob)
    rows = len(next(iter(series.values()))) if len(series) else 0
    if every == 1 or rows == 0:
        return series
    index = np.arange(0, rows, every)
    if index[-1] != rows - 1:
        index = np.append(index, rows - 1)
    return TimeSeries({name: series[name][index] for name in series})


def _numbers(values: np.ndarray) -> str:
    if np.isfinite(values).all():
        return ", ".join(map(repr, values.tolist()))
    return ", ".join(repr(v) if np.isfinite(v) else "null" for v in values.tolist())


def json_chunks(series: TimeSeries, run_id: str) -> Iterator[str]:
    """``{"run_id", "columns", "data": {column: [...]}}`` as text, in chunks (JSON has no
    NaN: a non-finite value is null)."""
    columns = list(series)
    yield f'{{"run_id": {json.dumps(run_id)}, "columns": {json.dumps(columns)}, "data": {{'
    for n, column in enumerate(columns):
        yield ("" if n == 0 else ", ") + json.dumps(column) + ": ["
        values = series[column]
        for start in range(0, len(values), CHUNK_ROWS):
            yield ("" if start == 0 else ", ") + _numbers(values[start : start + CHUNK_ROWS])
        yield "]"
    yield "}}"
