"""User-facing errors and their one-line formatting, shared by the CLI, the API and the dashboard.

Importing this module loads pydantic only, so every entry point can use it cheaply.
"""

from __future__ import annotations

from pydantic import ValidationError

__all__ = ["InputError", "format_validation_error"]

_UNION_TAGS = ("pid", "mpc1", "mpc2")


class InputError(Exception):
    """Bad input from a user (a flag, a file, a field); reported without a traceback, exit 2."""


def format_validation_error(error: ValidationError) -> str:
    """One line per problem: ``field: message (got value)``.

    Parameters
    ----------
    error : pydantic.ValidationError
        The error of a config model.

    Returns
    -------
    str
        The problems, one per line, each naming its dotted field.
    """
    lines = []
    for item in error.errors():
        loc = ".".join(str(p) for p in item["loc"] if p not in _UNION_TAGS)
        msg = item["msg"].removeprefix("Value error, ")
        where = f"{loc}: " if loc and not msg.startswith(loc.split(".")[-1]) else ""
        got = item.get("input")
        shown = "" if isinstance(got, dict) else f" (got {got!r})"
        lines.append(f"{where}{msg}{shown}")
    return "\n".join(lines)
