"""Store rows to API models."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from functools import lru_cache
from typing import Any

from fastapi import Response

from ddc_core import Metrics, SimulationConfig

from .models import RunLinks, RunPublic, RunSummary
from .store import RunRow, Store

__all__ = ["run_summary", "run_public", "run_config", "run_response", "timestamp"]


def timestamp(epoch_s: float | None) -> datetime | None:
    """UTC datetime of a stored epoch time."""
    return None if epoch_s is None else datetime.fromtimestamp(epoch_s, tz=UTC)


def _fields(row: RunRow) -> dict[str, Any]:
    base = f"/v1/runs/{row.id}"
    return dict(
        id=row.id,
        status=row.status,
        progress=min(max(row.progress, 0.0), 1.0),
        created_at=timestamp(row.created_at),
        started_at=timestamp(row.started_at),
        finished_at=timestamp(row.finished_at),
        error=row.error,
        message=row.message,
        stroke_exceeded=bool(row.stroke_exceeded),
        cancel_requested=bool(row.cancel_requested),
        attempt=row.attempt,
        worker=row.worker,
        sweep_id=row.sweep_id,
        sweep_index=row.sweep_index,
        metrics=Metrics.model_validate_json(row.metrics_json) if row.metrics_json else None,
        links=RunLinks(
            self=base, events=f"{base}/events", timeseries=f"{base}/timeseries", cancel=base
        ),
    )


def run_summary(row: RunRow) -> RunSummary:
    """The :class:`RunSummary` of a store row (lists)."""
    return RunSummary(**_fields(row))


def run_config(store: Store, row: RunRow) -> SimulationConfig:
    """The validated config of a run: its own, or its sweep's base with its overrides."""
    return SimulationConfig.model_validate_json(config_json_of(store, row))


def config_json_of(store: Store, row: RunRow) -> str:
    """The stored (already validated) config JSON of a run; a sweep point's is its base
    with its overrides, made once and then kept (the last 256)."""
    if row.config_json is not None:
        return row.config_json
    return _point_config_json(store, row.sweep_id or "", row.overrides_json or "{}")


@lru_cache(maxsize=256)
def _point_config_json(store: Store, sweep_id: str, overrides_json: str) -> str:
    from ddc_core.sweeps import apply_overrides

    sweep = store.get_sweep(sweep_id)
    base = SimulationConfig.model_validate_json(sweep.base_json if sweep else "{}")
    return apply_overrides(base, json.loads(overrides_json)).model_dump_json()


def run_response(
    store: Store,
    row: RunRow,
    config_json: str | None = None,
    status_code: int = 200,
    headers: dict[str, str] | None = None,
    time_limit_s: float | None = None,
) -> Response:
    """A :class:`RunPublic` answer spliced from the summary, the stored config JSON and
    the server's wall-clock limit.

    The config was validated when it was stored: parsing and re-serialising it for
    every answer would hold the interpreter for tens of ms with a large trajectory.
    """
    summary = run_summary(row).model_dump_json()
    config = config_json if config_json is not None else config_json_of(store, row)
    return Response(
        f'{summary[:-1]}, "config": {config}, "time_limit_s": {json.dumps(time_limit_s)}}}',
        status_code=status_code,
        media_type="application/json",
        headers=headers,
    )


def run_public(row: RunRow, config: SimulationConfig) -> RunPublic:
    """The :class:`RunPublic` of a store row with its ``config``."""
    return RunPublic(**_fields(row), config=config)
