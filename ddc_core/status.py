"""The one status vocabulary of a closed-loop run."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["RunStatus"]


class RunStatus(StrEnum):
    """How a closed-loop run stands; the values are plain lower-case strings.

    ``running``
        Still advancing (a live session, or a batch run before its end).
    ``completed``
        Covered its whole duration inside the stroke.
    ``stroke_exceeded``
        The load left the stroke (abs(x) > ``stroke_limit_m``); the run stopped there.
    ``cancelled``
        A ``should_stop`` callback ended it early.
    ``error``
        The controller raised; the run stopped at that step.

    The job API has its own lifecycle (queued, running, succeeded, failed, cancelled);
    the server maps these values onto it.
    """

    RUNNING = "running"
    COMPLETED = "completed"
    STROKE_EXCEEDED = "stroke_exceeded"
    CANCELLED = "cancelled"
    ERROR = "error"
