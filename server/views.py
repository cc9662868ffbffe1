"""Store rows to API models."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from ddc_core import Metrics, SimulationConfig

from .models import RunLinks, RunPublic, RunSummary
from .store import RunRow, Store

__all__ = ["run_summary", "run_public", "run_config", "timestamp"]


def timestamp(epoch_s: float | None) -> datetime | None:
    """UTC datetime of a stored epoch time."""
    return None if epoch_s is None else datetime.fromtimestamp(epoch_s, tz=UTC)


def _fields(row: RunRow) -> dict[str, Any]:
    base = f"/v1/runs/{row.id}"
    return dict(
        id=row.id, status=row.status, progress=min(max(row.progress, 0.0), 1.0),
        created_at=timestamp(row.created_at), started_at=timestamp(row.started_at),
        finished_at=timestamp(row.finished_at), error=row.error, message=row.message,
        stroke_exceeded=bool(row.stroke_exceeded), cancel_requested=bool(row.cancel_requested),
        attempt=row.attempt, worker=row.worker, sweep_id=row.sweep_id,
        sweep_index=row.sweep_index,
        metrics=Metrics.model_validate_json(row.metrics_json) if row.metrics_json else None,
        links=RunLinks(self=base, events=f"{base}/events", timeseries=f"{base}/timeseries",
                       cancel=base))


def run_summary(row: RunRow) -> RunSummary:
    """The :class:`RunSummary` of a store row (lists)."""
    return RunSummary(**_fields(row))


def run_config(store: Store, row: RunRow) -> SimulationConfig:
    """The validated config of a run: its own, or its sweep's base with its overrides."""
    from ddc_core.sweeps import apply_overrides

    if row.config_json is not None:
        return SimulationConfig.model_validate_json(row.config_json)
    sweep = store.get_sweep(row.sweep_id or "")
    base = SimulationConfig.model_validate_json(sweep.base_json if sweep else "{}")
    return apply_overrides(base, row.overrides)


def run_public(row: RunRow, config: SimulationConfig) -> RunPublic:
    """The :class:`RunPublic` of a store row with its ``config``."""
    return RunPublic(**_fields(row), config=config)
