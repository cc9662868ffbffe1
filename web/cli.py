"""``ddc dashboard``: the live dashboard alone (``ddc serve`` starts it beside the API)."""

from __future__ import annotations

import argparse
import os
import threading

from .defaults import DEFAULT_HOST, DEFAULT_IDLE_TIMEOUT_S, DEFAULT_MAX_SESSIONS, DEFAULT_PORT

__all__ = ["add_dashboard_args", "add_classroom_args", "classroom_options", "run_dashboard"]


def add_classroom_args(parser: argparse.ArgumentParser) -> None:
    """The flags ``ddc dashboard`` and ``ddc serve`` share: sessions, embedding, idle time."""
    parser.add_argument(
        "--max-sessions",
        type=int,
        default=None,
        help="live dashboard sessions at once; later tabs wait in line "
        f"(DDC_MAX_SESSIONS, default {DEFAULT_MAX_SESSIONS})",
    )
    parser.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="a web page origin (https://host[:port]) besides the "
        "dashboard's own that may embed it and open its websocket; "
        "repeat for several",
    )
    parser.add_argument(
        "--idle-timeout",
        type=float,
        default=DEFAULT_IDLE_TIMEOUT_S / 60,
        metavar="MIN",
        help="minutes without input after which a live "
        "session ends and frees its slot "
        f"(default {DEFAULT_IDLE_TIMEOUT_S / 60:g})",
    )


def classroom_options(args: argparse.Namespace) -> dict:
    """``start_dashboard`` keywords from the shared flags (and ``DDC_MAX_SESSIONS``);
    InputError naming a bad flag or setting."""
    from ddc_core.errors import InputError

    from .origins import normalize_origin

    max_sessions, source = args.max_sessions, "--max-sessions"
    if max_sessions is None:
        source = "DDC_MAX_SESSIONS"
        text = os.environ.get(source, str(DEFAULT_MAX_SESSIONS))
        try:
            max_sessions = int(text)
        except ValueError:
            raise InputError(f"{source}: must be a whole number 1..1000, got {text!r}") from None
    if not 1 <= max_sessions <= 1000:
        raise InputError(f"{source}: must be 1..1000, got {max_sessions}")

    if not 1 / 60 <= args.idle_timeout <= 1440:
        raise InputError(f"--idle-timeout: must be 0.0167..1440 min, got {args.idle_timeout:g}")
    try:
        origins = [normalize_origin(o) for o in args.allow_origin]
    except ValueError as exc:
        raise InputError(f"--{str(exc).replace('_', '-')}") from exc
    return {
        "max_sessions": max_sessions,
        "allow_origins": origins,
        "idle_timeout_s": args.idle_timeout * 60,
    }


def add_dashboard_args(parser: argparse.ArgumentParser) -> None:
    """The ``dashboard`` subcommand's flags."""
    parser.add_argument("--host", default=DEFAULT_HOST, help="address to listen on")
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT})"
    )
    parser.add_argument(
        "--api-url",
        help="job API base URL, e.g. http://127.0.0.1:8000; "
        "without it the runs panel says the API is not connected. With API "
        "keys, each user enters their own key in the dashboard",
    )
    add_classroom_args(parser)


def run_dashboard(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """Serve the dashboard until Ctrl-C (or until ``stop`` is set)."""
    from ddc_core.errors import InputError

    from .app import start_dashboard

    options = classroom_options(args)
    try:
        dashboard = start_dashboard(args.host, args.port, args.api_url, **options)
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
