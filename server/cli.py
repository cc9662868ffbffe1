"""``ddc serve``'s API half: its arguments and runner (``ddc_cli`` adds the dashboard beside it)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .settings import Settings

__all__ = ["add_serve_args", "run_serve"]

log = logging.getLogger("ddc.server")


def add_serve_args(p: argparse.ArgumentParser) -> None:
    """The ``serve`` flags; each falls back to its ``DDC_*`` variable, then the default."""
    p.add_argument("--host", help="listen address (DDC_HOST, default 127.0.0.1)")
    p.add_argument("--port", type=int, help="API port (DDC_PORT, default 8000)")
    p.add_argument("--data-dir", type=Path,
                   help="folder of the SQLite store (DDC_DATA_DIR, default ./ddc-data)")
    p.add_argument("--workers", type=int,
                   help="local simulation processes (DDC_WORKERS, default min(2, cores))")
    p.add_argument("--executor",
                   help="'local' or 'dask://HOST:PORT' (DDC_EXECUTOR, default local)")
    p.add_argument("--dashboard-port", type=int,
                   help="viser dashboard port, 0 disables it (DDC_DASHBOARD_PORT, default 8080)")
    p.add_argument("--log-level", default="info",
                   choices=["debug", "info", "warning", "error"])


Sidecar = Callable[[Settings], Any]


def run_serve(args: argparse.Namespace, sidecar: Sidecar | None = None) -> int:
    """Serve the API with uvicorn until stopped.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``serve`` flags.
    sidecar : callable, optional
        Started with the resolved settings before the API serves; whatever it returns is
        stopped (its ``stop()``) when the API stops. ``ddc serve`` starts the dashboard so.
    """
    import uvicorn

    from .app import create_app

    try:
        settings = Settings.from_env(host=args.host, port=args.port, data_dir=args.data_dir,
                                     workers=args.workers, executor=args.executor,
                                     dashboard_port=args.dashboard_port)
        logging.basicConfig(level=args.log_level.upper(),
                            format="%(levelname)s %(name)s: %(message)s")
        logging.getLogger("httpx").setLevel(logging.WARNING)  # the dashboard's API polling
        app = create_app(settings)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    started = sidecar(settings) if sidecar is not None else None
    try:
        uvicorn.run(app, host=settings.host, port=settings.port, log_level=args.log_level,
                    access_log=False)
    finally:
        if started is not None:
            started.stop()
    return 0

