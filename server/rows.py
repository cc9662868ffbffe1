"""Typed rows of the store: what ``server.store.Store`` returns instead of dicts."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

__all__ = ["RunRow", "SweepRow"]


@dataclass(frozen=True)
class RunRow:
    """One row of ``runs``; ``config_json`` is None for sweep points and summaries."""

    id: str
    owner: str
    status: str
    progress: float
    created_at: float
    started_at: float | None
    finished_at: float | None
    error: str | None
    message: str | None
    stroke_exceeded: int
    metrics_json: str | None
    sweep_id: str | None
    sweep_index: int | None
    overrides_json: str | None
    worker: str | None
    attempt: int
    cancel_requested: int
    seq: int
    config_json: str | None = None

    @property
    def overrides(self) -> dict[str, Any]:
        """The sweep point's overrides ({} for a single run)."""
        return json.loads(self.overrides_json) if self.overrides_json else {}


@dataclass(frozen=True)
class SweepRow:
    """One row of ``sweeps``."""

    id: str
    owner: str
    created_at: float
    base_json: str
    grid_json: str
    total: int
