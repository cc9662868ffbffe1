"""The run states of the API, and the one mapping from how ``simulate()`` ended."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["ApiStatus", "ACTIVE", "FINAL", "from_core_status"]


class ApiStatus(StrEnum):
    """A run's state: queued -> running -> succeeded | failed | cancelled."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


ACTIVE = (ApiStatus.QUEUED, ApiStatus.RUNNING)
FINAL = (ApiStatus.SUCCEEDED, ApiStatus.FAILED, ApiStatus.CANCELLED)

_FROM_CORE = {"completed": ApiStatus.SUCCEEDED, "stroke_exceeded": ApiStatus.FAILED,
              "cancelled": ApiStatus.CANCELLED}


def from_core_status(core_status: str) -> ApiStatus:
    """The API state of a finished simulation: completed -> succeeded, cancelled ->
    cancelled, stroke_exceeded -> failed (its metrics and series are kept)."""
    return _FROM_CORE[str(getattr(core_status, "value", core_status))]
