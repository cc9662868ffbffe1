"""``ddc serve``: its arguments and runner (registered lazily from ``ddc_core.cli``)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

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


def run_serve(args: argparse.Namespace) -> int:
    """Start the dashboard (when ``web`` is importable) and serve the API with uvicorn."""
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
    dashboard = _start_dashboard(settings)
    try:
        uvicorn.run(app, host=settings.host, port=settings.port, log_level=args.log_level,
                    access_log=False)
    finally:
        if dashboard is not None:
            dashboard.stop()
    return 0


def _start_dashboard(settings: Settings):
    if settings.dashboard_port == 0:
        return None
    try:
        from web.app import start_dashboard
    except ImportError as exc:
        log.info("dashboard not started (web is not importable: %s); serving the API alone", exc)
        return None
    from .auth import load_keys

    api_url = f"http://{settings.host}:{settings.port}"
    keys = load_keys(settings.api_keys)
    # With keys, the dashboard's runs panel submits and lists as the file's first key.
    api_key = next(iter(keys)) if keys else None
    return start_dashboard(settings.host, settings.dashboard_port, api_url, api_key=api_key)
