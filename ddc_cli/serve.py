"""``ddc serve``: the job API (``server``) with the live dashboard (``web``) beside it."""

from __future__ import annotations

import argparse
import logging

__all__ = ["add_serve_args", "run_serve"]

log = logging.getLogger("ddc.serve")


def add_serve_args(p: argparse.ArgumentParser) -> None:
    """The ``serve`` flags: the API's (``server.cli``) and the dashboard's classroom ones."""
    from server.cli import add_serve_args as add_api_args
    from web.cli import add_classroom_args

    add_api_args(p)
    add_classroom_args(p)


def run_serve(args: argparse.Namespace) -> int:
    """Serve the API, with the dashboard on ``settings.dashboard_port`` (0 disables it)."""
    from server.cli import run_serve as run_api
    from web.cli import classroom_options

    options = classroom_options(args)  # bad flags are refused before anything starts
    return run_api(args, sidecar=lambda settings: _start_dashboard(settings, options))


def _check_dashboard_port_then_warm(settings) -> None:
    """Refuse a busy ``--dashboard-port``, then compile what numba's cache lacks.

    Called once the API's settings are valid and its port is bound, so every bad flag or
    busy port is reported at once, not after a cold cache's compile.
    """
    import sys

    from ddc_core.warmup import TASKS, warm
    from server.cli import bind_port

    if settings.dashboard_port != 0:
        bind_port(settings.host, settings.dashboard_port, "--dashboard-port").close()
    warm(TASKS, sys.stderr)


def _start_dashboard(settings, options: dict):
    """Start the dashboard for ``settings``; it talks to the API over HTTP like any client.

    ``settings.port`` is the API's port as bound (so ``--port 0`` works); a busy
    ``--dashboard-port`` is a ValueError naming the flag, never a silent move. The dashboard
    holds no API key: with ``DDC_API_KEYS`` each dashboard user enters their own.
    """
    _check_dashboard_port_then_warm(settings)
    if settings.dashboard_port == 0:
        return None
    from web.app import start_dashboard

    api_url = f"http://{settings.host}:{settings.port}"
    return start_dashboard(settings.host, settings.dashboard_port, api_url, **options)
