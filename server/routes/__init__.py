"""The ``/v1`` routers."""

from .runs import router as runs_router
from .studies import router as studies_router
from .sweeps import router as sweeps_router
from .system import router as system_router
from .tries import router as tries_router

__all__ = ["runs_router", "studies_router", "sweeps_router", "system_router", "tries_router"]
