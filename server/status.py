"""The run states of the API, and the one mapping from the core's :class:`RunStatus`."""

from __future__ import annotations

from enum import StrEnum

from ddc_core.status import RunStatus

__all__ = ["ApiStatus", "ACTIVE", "FINAL", "from_core_status"]


class ApiStatus(StrEnum):
    """A run's state: queued -> running -> succeeded | failed | cancelled | timed_out."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"
    TIMED_OUT = "timed_out"


ACTIVE = (ApiStatus.QUEUED, ApiStatus.RUNNING)
FINAL = (ApiStatus.SUCCEEDED, ApiStatus.FAILED, ApiStatus.CANCELLED, ApiStatus.TIMED_OUT)

_FROM_CORE = {
    RunStatus.COMPLETED: ApiStatus.SUCCEEDED,
    RunStatus.STROKE_EXCEEDED: ApiStatus.FAILED,
    RunStatus.CANCELLED: ApiStatus.CANCELLED,
    RunStatus.ERROR: ApiStatus.FAILED,
}


def from_core_status(core_status: RunStatus) -> ApiStatus:
    """The API state of a finished simulation: completed -> succeeded, cancelled ->
    cancelled, stroke_exceeded and error -> failed (metrics and series are kept).
    ``running`` is no final state: a KeyError."""
    return _FROM_CORE[core_status]
