"""``ddc serve``'s API half: its arguments and runner (``ddc_cli`` adds the dashboard beside it)."""

from __future__ import annotations

import argparse
import logging
import socket
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ddc_core import stops
from ddc_core.errors import format_validation_error

from .settings import Settings

__all__ = ["add_serve_args", "run_serve", "bind_port", "service_url"]

log = logging.getLogger("ddc.server")


def add_serve_args(p: argparse.ArgumentParser) -> None:
    """The ``serve`` flags; each falls back to its ``DDC_*`` variable, then the default."""
    p.add_argument("--host", help="listen address (DDC_HOST, default 127.0.0.1)")
    p.add_argument("--port", type=int, help="API port, 0 for any free one (DDC_PORT, default 8000)")
    p.add_argument(
        "--data-dir",
        type=Path,
        help="folder of the SQLite store (DDC_DATA_DIR, default ./ddc-data)",
    )
    p.add_argument(
        "--workers",
        type=int,
        help="local simulation processes (DDC_WORKERS, default min(2, cores))",
    )
    p.add_argument(
        "--executor",
        help="'local', 'dask://HOST:PORT' or 'tls://HOST:PORT' (DDC_EXECUTOR, default local)",
    )
    p.add_argument(
        "--dashboard-port",
        type=int,
        help="viser dashboard port, 0 disables it (DDC_DASHBOARD_PORT, default 8080)",
    )
    p.add_argument(
        "--allow-keyless",
        action="store_true",
        default=None,
        help="serve a non-loopback --host without DDC_API_KEYS (DDC_ALLOW_KEYLESS; "
        "refused otherwise: anyone who reaches it could read and submit every run)",
    )
    p.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])


Sidecar = Callable[[Settings], Any]


def bind_port(host: str, port: int, flag: str) -> socket.socket:
    """A listening socket on ``host:port``; ValueError naming ``flag`` when it is taken."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ValueError(
            f"{flag} {port}: cannot listen on {host}:{port} ({exc.strerror or exc})"
        ) from None
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def _refuse_keyless_non_loopback(settings: Settings) -> None:
    """A ValueError for a non-loopback bind without keys, unless explicitly allowed."""
    from .app import is_loopback

    if settings.api_keys is None and not is_loopback(settings.host) and not settings.allow_keyless:
        raise ValueError(
            f"--host {settings.host}: refusing to serve a non-loopback address without API "
            "keys; set DDC_API_KEYS to a key file, or allow it with --allow-keyless "
            "(DDC_ALLOW_KEYLESS=1)"
        )


def service_url(host: str, port: int) -> str:
    """The address a browser on this machine opens for a service bound to ``host:port``."""
    host = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(host, host)
    return f"http://{f'[{host}]' if ':' in host else host}:{port}"


def _announce_when_started(server: Any, settings: Settings, sidecar: Any) -> None:
    """Print one line per service with its address once uvicorn serves (``--port 0`` too)."""
    lines = [f"API {service_url(settings.host, settings.port)} (docs /docs)"]
    if getattr(sidecar, "url", None):
        lines.append(f"dashboard {sidecar.url}")

    def announce() -> None:
        while not server.started:
            if server.should_exit:
                return
            time.sleep(0.05)
        print("\n".join(lines), flush=True)

    threading.Thread(target=announce, name="ddc-announce", daemon=True).start()


def run_serve(args: argparse.Namespace, sidecar: Sidecar | None = None) -> int:
    """Serve the API with uvicorn until SIGINT or SIGTERM: both stop it cleanly (runs in
    flight are queued again, the WAL is checkpointed, the sidecar stopped) and return
    ``128 + signal`` (130, 143), as shells expect.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``serve`` flags.
    sidecar : callable, optional
        Started with the resolved settings (its ``port`` the one actually bound) before
        the API serves; whatever it returns is stopped (its ``stop()``) when the API
        stops. ``ddc serve`` starts the dashboard so.
    """
    import uvicorn

    from .app import create_app
    from .http_limits import http_protocol

    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("httpx").setLevel(logging.WARNING)  # the dashboard's API polling
    try:
        settings = Settings.from_env(
            host=args.host,
            port=args.port,
            data_dir=args.data_dir,
            workers=args.workers,
            executor=args.executor,
            dashboard_port=args.dashboard_port,
            allow_keyless=args.allow_keyless,
        )
        _refuse_keyless_non_loopback(settings)
        sock = bind_port(settings.host, settings.port, "--port")
        settings = settings.model_copy(update={"port": sock.getsockname()[1]})
        app = create_app(settings)
    except ValidationError as exc:
        print(f"error: {format_validation_error(exc)}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    started, server, code = None, None, 0
    previous = stops.install()
    try:
        started = sidecar(settings) if sidecar is not None else None
        config = uvicorn.Config(
            app, log_level=args.log_level, access_log=False, http=http_protocol(settings)
        )
        server = uvicorn.Server(config)
        _announce_when_started(server, settings, started)
        server.run(sockets=[sock])
    except stops.Stopped as stop:  # after uvicorn's shutdown (lifespan ended), or before it
        code = stop.exit_code
        if server is None or not server.started:  # no lifespan stopped the workers
            app.state.executor.shutdown()
    except ValueError as exc:  # the sidecar's port
        print(f"error: {exc}", file=sys.stderr)
        app.state.executor.shutdown()
        return 2
    finally:
        stops.restore(previous)
        if started is not None:
            started.stop()
        sock.close()
    return code
