"""The ``ddc`` command: a thin composition of the core's, the server's and the dashboard's commands.

``ddc_core`` knows nothing of ``server`` or ``web``; this package is the one place that puts
them together. Each subcommand's module is imported only when its parser is built, and the
heavy libraries (numba, scipy, uvicorn, viser) only when a command runs.
"""

from __future__ import annotations

import argparse
import sys

from ddc_core import cli as core_cli
from ddc_core.errors import InputError, format_validation_error

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from web.cli import add_dashboard_args, run_dashboard

    from . import serve

    parser = argparse.ArgumentParser(
        prog="ddc", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Energy-optimal control of Discrete Displacement Cylinder drives.")
    sub = parser.add_subparsers(dest="command", required=True)
    core_cli.add_commands(sub)
    p = sub.add_parser("serve", help="serve the job API and the live dashboard")
    serve.add_serve_args(p)
    p.set_defaults(func=serve.run_serve)
    p = sub.add_parser("dashboard", help="serve the live 3D dashboard alone")
    add_dashboard_args(p)
    p.set_defaults(func=run_dashboard)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ddc`` console script: user errors exit 2 with one line, no traceback."""
    from pydantic import ValidationError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ValidationError as exc:
        print(f"error: {format_validation_error(exc)}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
