"""The ``ddc`` command: a thin composition of the core's, the server's and the dashboard's commands.

``ddc_core`` knows nothing of ``server`` or ``web``; this package is the one place that puts
them together. Building the parser imports pydantic and the config models only; the heavy
libraries (numba, scipy, uvicorn, viser) load when a command runs. ``serve`` (once its
settings and ports are checked) and ``dashboard`` compile the solver kernels when numba's
cache lacks them, saying so on stderr (``ddc warmup`` does it ahead).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from ddc_core import __version__, stops
from ddc_core import cli as core_cli
from ddc_core.errors import InputError, format_validation_error

__all__ = ["build_parser", "main"]


def _warm_then(command: Callable[[argparse.Namespace], int]):
    """``command`` after compiling any kernel it may need that numba's cache lacks."""

    def run(args: argparse.Namespace) -> int:
        from ddc_core.warmup import TASKS, warm

        warm(TASKS, sys.stderr)
        return command(args)

    return run


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from web.cli import add_dashboard_args, run_dashboard

    from . import serve

    formatter = core_cli.HelpFormatter
    parser = argparse.ArgumentParser(
        prog="ddc",
        formatter_class=formatter,
        description="Energy-optimal control of Discrete Displacement Cylinder drives.",
    )
    parser.add_argument("--version", action="version", version=f"ddc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    core_cli.add_commands(sub, formatter)
    p = sub.add_parser(
        "serve", help="serve the job API and the live dashboard", formatter_class=formatter
    )
    serve.add_serve_args(p)
    p.set_defaults(func=serve.run_serve)  # compiles after its flags and ports are checked
    p = sub.add_parser(
        "dashboard", help="serve the live 3D dashboard alone", formatter_class=formatter
    )
    add_dashboard_args(p)
    p.set_defaults(func=_warm_then(run_dashboard))
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ddc`` console script.

    User errors exit 2 with one line, no traceback; Ctrl-C (SIGINT) and SIGTERM end the
    command and every process it started, print one line and exit 130 or 143.
    """
    from pydantic import ValidationError

    args = build_parser().parse_args(argv)
    previous = stops.install()
    try:
        code = int(args.func(args))
    except stops.Stopped as stop:
        return _stopped(stop)
    except ValidationError as exc:
        print(f"error: {format_validation_error(exc)}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        stops.restore(previous)  # a caller's own handlers (main() called in-process)
    handled = stops.received()  # a command that handled the stop itself (serve, dashboard)
    return _stopped(handled) if handled is not None else code


def _stopped(stop: stops.Stopped) -> int:
    print(f"ddc: {stop.line}", file=sys.stderr, flush=True)
    return stop.exit_code
