"""Request bodies without NaN, Infinity or lone surrogates; error bodies always valid JSON.

Python's JSON reader takes ``NaN``, ``Infinity``, ``-Infinity`` and ``1e999`` (as inf),
none of which is JSON, and ``"\ud800"`` (a lone UTF-16 surrogate, which no UTF-8 text can
hold). Routes of :class:`StrictJsonRoute` read bodies so that such a value (or a key) is a
422 naming its place in the body; :func:`json_safe` turns any non-finite float left in an
error body into its text and escapes any lone surrogate, so an answer is never a 500 from
the JSON encoder.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import HTTPException, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.routing import APIRoute

__all__ = ["StrictJsonRoute", "parse_strict_json", "json_safe"]


class _NonFinite:
    """Stands in for a non-finite number while the body is read."""

    def __init__(self, text: str):
        self.text = text


def _number(text: str) -> float | _NonFinite:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


# A float literal that may be too large for a double: a three-digit exponent, or 309 or
# more digits in a row. Only a body holding one is parsed with a check of every float.
_MAY_OVERFLOW = re.compile(r"[eE]\+?[0-9]{3}|[0-9]{309}")
_SURROGATE = re.compile("[\ud800-\udfff]")
_ESCAPED_SURROGATE = re.compile(r"\\u[dD][89a-fA-F][0-9a-fA-F]{2}")


def _bad(value: Any) -> bool:
    return isinstance(value, _NonFinite) or (
        isinstance(value, str) and _SURROGATE.search(value) is not None
    )


def _find(value: Any, path: list) -> tuple[list, Any] | None:
    """The path to the first non-finite number or lone surrogate (in a value or a key)."""
    if _bad(value):
        return path, value
    items = (
        value.items()
        if isinstance(value, dict)
        else (enumerate(value) if isinstance(value, list) else ())
    )
    for key, item in items:
        if _bad(key):
            return [*path, key], key
        found = _find(item, [*path, key])
        if found is not None:
            return found
    return None


def _escaped(text: str) -> str:
    return _SURROGATE.sub(lambda m: f"\\u{ord(m.group()):04x}", text)


def _unencodable(path: list, bad: str) -> HTTPException:
    place = [_escaped(p) if isinstance(p, str) else p for p in path]
    where = ".".join(str(p) for p in place)
    return HTTPException(
        422,
        [
            {
                "type": "unicode",
                "loc": ["body", *place],
                "msg": f"{where}: text with a lone surrogate ({_escaped(bad)}) is not "
                f"valid Unicode",
                "input": _escaped(bad),
            }
        ],
    )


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
    if _MAY_OVERFLOW.search(text):
        data = json.loads(text, parse_constant=constant, parse_float=number)
    else:  # no number in it can overflow to inf: floats parse natively (a 100x faster)
        data = json.loads(text, parse_constant=constant)
    if _ESCAPED_SURROGATE.search(text):
        found = _find(data, [])
        if found is not None and isinstance(found[1], str):
            raise _unencodable(*found)
    if seen:
        path, value = _find(data, []) or ([], _NonFinite("?"))
        text = value.text if isinstance(value, _NonFinite) else str(value)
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


OFF_LOOP_BYTES = 64 * 1024
"""Bodies larger than this are parsed in a worker thread, not on the event loop."""


class _StrictJsonRequest(Request):
    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
            if len(body) > OFF_LOOP_BYTES:
                self._json = await run_in_threadpool(parse_strict_json, body)
            else:
                self._json = parse_strict_json(body)
        return self._json


class StrictJsonRoute(APIRoute):
    """An ``APIRoute`` whose JSON body is read by :func:`parse_strict_json`."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict_handler(request: Request) -> Response:
            return await handler(_StrictJsonRequest(request.scope, request.receive))

        return strict_handler


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by its text (``"nan"``, ``"inf"``)
    and every lone surrogate in a text escaped (``"\\ud800"``)."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, str):
        return _escaped(value)
    if isinstance(value, dict):
        return {json_safe(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
