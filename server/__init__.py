"""server: the ddc job API (FastAPI) with a SQLite store and local or Dask executors.

``ddc serve`` runs it; ``server.app.create_app(settings)`` builds the ASGI app. The
store is the source of truth: executors only compute. Importing this package imports
nothing from the web stack, so ``ddc_core.cli`` can register ``serve`` cheaply.
"""

__all__ = [
    "allow",
    "app",
    "auth",
    "cli",
    "cost",
    "data_lock",
    "deps",
    "dispatcher",
    "docs",
    "executors",
    "fair_queue",
    "frame_headers",
    "http_limits",
    "limits",
    "local_workers",
    "metrics",
    "models",
    "quota",
    "routes",
    "rows",
    "settings",
    "status",
    "store",
    "store_sweeps",
    "streams",
    "strict_json",
    "sweep_points",
    "timeseries",
    "views",
    "worker",
]
