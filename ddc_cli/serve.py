"""``ddc serve``: the job API (``server``) with the live dashboard (``web``) beside it."""

from __future__ import annotations

import argparse
import logging

__all__ = ["add_serve_args", "run_serve"]

log = logging.getLogger("ddc.serve")


def add_serve_args(p: argparse.ArgumentParser) -> None:
    """The ``serve`` flags: the API's (``server.cli``)."""
    from server.cli import add_serve_args as add_api_args

    add_api_args(p)


def run_serve(args: argparse.Namespace) -> int:
    """Serve the API, with the dashboard on ``settings.dashboard_port`` (0 disables it)."""
    from server.cli import run_serve as run_api

    return run_api(args, sidecar=_start_dashboard)


def _start_dashboard(settings):
    """Start the dashboard for ``settings``; it talks to the API over HTTP like any client.

    ``settings.port`` is the API's port as bound (so ``--port 0`` works); a busy
    ``--dashboard-port`` is a ValueError naming the flag, never a silent move.
    """
    if settings.dashboard_port == 0:
        return None
    from server.auth import load_keys
    from server.cli import bind_port
    from web.app import start_dashboard

    bind_port(settings.host, settings.dashboard_port, "--dashboard-port").close()
    api_url = f"http://{settings.host}:{settings.port}"
    keys = load_keys(settings.api_keys)
    # With keys, the dashboard's runs panel submits and lists as the file's first key.
    api_key = next(iter(keys)) if keys else None
    return start_dashboard(settings.host, settings.dashboard_port, api_url, api_key=api_key)
