"""``ddc dashboard``: the live dashboard alone (``ddc serve`` starts it beside the API)."""

from __future__ import annotations

import argparse
import threading

from .defaults import DEFAULT_HOST, DEFAULT_MAX_SESSIONS, DEFAULT_PORT

__all__ = ["add_dashboard_args", "run_dashboard"]


def add_dashboard_args(parser: argparse.ArgumentParser) -> None:
    """The ``dashboard`` subcommand's flags."""
    parser.add_argument("--host", default=DEFAULT_HOST, help="address to listen on")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"port (default {DEFAULT_PORT})")
    parser.add_argument("--api-url", help="job API base URL, e.g. http://127.0.0.1:8000; "
                        "without it the runs panel says the API is not connected")
    parser.add_argument("--max-sessions", type=int, default=DEFAULT_MAX_SESSIONS,
                        help=f"live sessions at once (default {DEFAULT_MAX_SESSIONS})")


def run_dashboard(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """Serve the dashboard until Ctrl-C (or until ``stop`` is set)."""
    from ddc_core.errors import InputError

    from .app import start_dashboard

    try:
        dashboard = start_dashboard(args.host, args.port, args.api_url,
                                    max_sessions=args.max_sessions)
    except ValueError as exc:
        raise InputError(f"--{str(exc).replace('_', '-')}") from exc
    except OSError as exc:
        raise InputError(f"--port {args.port}: cannot listen on {args.host} ({exc})") from exc
    api = args.api_url or "not connected"
    print(f"ddc dashboard on {dashboard.url} (job API: {api}); Ctrl-C stops it", flush=True)
    stop = stop or threading.Event()
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        dashboard.stop()
    return 0
