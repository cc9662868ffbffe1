"""Store rows to API models."""

from __future__ import annotations

import json
from datetime import UTC, datetime

from ddc_core import Metrics, SimulationConfig

from .models import RunLinks, RunPublic

__all__ = ["run_public", "timestamp"]


def timestamp(epoch_s: float | None) -> datetime | None:
    """UTC datetime of a stored epoch time."""
    return None if epoch_s is None else datetime.fromtimestamp(epoch_s, tz=UTC)


def run_public(row: dict, config: SimulationConfig | None = None) -> RunPublic:
    """The :class:`RunPublic` of a store row; ``config`` saves re-reading a known config."""
    base = f"/v1/runs/{row['id']}"
    return RunPublic(
        id=row["id"], status=row["status"], progress=min(max(row["progress"], 0.0), 1.0),
        created_at=timestamp(row["created_at"]), started_at=timestamp(row["started_at"]),
        finished_at=timestamp(row["finished_at"]), error=row["error"], message=row["message"],
        stroke_exceeded=bool(row["stroke_exceeded"]),
        cancel_requested=bool(row["cancel_requested"]), attempt=row["attempt"],
        worker=row["worker"], sweep_id=row["sweep_id"], sweep_index=row["sweep_index"],
        config=config or SimulationConfig.model_validate_json(row["config_json"]),
        metrics=(Metrics.model_validate(json.loads(row["metrics_json"]))
                 if row["metrics_json"] else None),
        links=RunLinks(self=base, events=f"{base}/events", timeseries=f"{base}/timeseries",
                       cancel=base))
