"""Request bodies without NaN or Infinity, and error bodies that are always valid JSON.

Python's JSON reader takes ``NaN``, ``Infinity``, ``-Infinity`` and ``1e999`` (as inf),
none of which is JSON. Routes of :class:`StrictJsonRoute` read bodies so that such a value
is a 422 naming its place in the body; :func:`json_safe` turns any non-finite float left
in an error body into its text, so an answer is never a 500 from the JSON encoder.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import HTTPException, Request, Response
from fastapi.routing import APIRoute

__all__ = ["StrictJsonRoute", "parse_strict_json", "json_safe"]


class _NonFinite:
    """Stands in for a non-finite number while the body is read."""

    def __init__(self, text: str):
        self.text = text


def _number(text: str) -> float | _NonFinite:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


def _find(value: Any, path: list) -> tuple[list, str] | None:
    if isinstance(value, _NonFinite):
        return path, value.text
    items = (
        value.items()
        if isinstance(value, dict)
        else (enumerate(value) if isinstance(value, list) else ())
    )
    for key, item in items:
        found = _find(item, [*path, key])
        if found is not None:
            return found
    return None


def parse_strict_json(body: bytes) -> Any:
    """``json.loads`` that answers 422 naming the place of a non-finite number."""
    seen: list[bool] = []

    def constant(text: str) -> _NonFinite:
        seen.append(True)
        return _NonFinite(text)

    def number(text: str) -> float | _NonFinite:
        value = _number(text)
        if isinstance(value, _NonFinite):
            seen.append(True)
        return value

    try:
        text = body.decode("utf-8") if isinstance(body, bytes) else body
    except UnicodeDecodeError as exc:
        raise json.JSONDecodeError(f"the body is not UTF-8 ({exc.reason})", "", exc.start) from None
    data = json.loads(text, parse_constant=constant, parse_float=number)
    if seen:
        path, text = _find(data, []) or ([], "?")
        where = ".".join(str(p) for p in path)
        raise HTTPException(
            422,
            [
                {
                    "type": "finite_number",
                    "loc": ["body", *path],
                    "msg": f"{where}: {text} is not a finite number (JSON has no NaN or Infinity)",
                    "input": text,
                }
            ],
        )
    return data


class _StrictJsonRequest(Request):
    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = parse_strict_json(await self.body())
        return self._json


class StrictJsonRoute(APIRoute):
    """An ``APIRoute`` whose JSON body is read by :func:`parse_strict_json`."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict_handler(request: Request) -> Response:
            return await handler(_StrictJsonRequest(request.scope, request.receive))

        return strict_handler


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by its text (``"nan"``, ``"inf"``)."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
