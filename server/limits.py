"""Request limits: body size (413), sweep size (422), queued work (429); see also ``cost``.

422 answers use FastAPI's validation shape, ``{"detail": [{"loc", "msg", "input",
"ctx": {"limit"}}]}``, so clients read every rejection the same way.
"""

from __future__ import annotations

import json

from fastapi import HTTPException

from .strict_json import json_safe

__all__ = ["BodySizeLimit", "limit_error", "check_queue", "RETRY_AFTER_S", "SUBMIT_LIMITS"]

RETRY_AFTER_S = 5

SUBMIT_LIMITS: dict[int | str, dict[str, str]] = {
    429: {"description": "This key has too much queued work; see Retry-After."},
    507: {"description": "This key stores its storage quota or more."},
}
"""The OpenAPI answers of a submit (a run or a sweep) refused by a per-key limit."""


def limit_error(loc: list, message: str, value, limit) -> HTTPException:
    """A 422 naming the field, the value and the limit."""
    return HTTPException(
        422,
        json_safe(
            [
                {
                    "type": "limit",
                    "loc": ["body", *loc],
                    "msg": message,
                    "input": value,
                    "ctx": {"limit": limit},
                }
            ]
        ),
    )


def check_queue(active: int, new: int, limit: int) -> None:
    """429 (with Retry-After) when ``new`` more runs would pass the per-key limit."""
    if active + new > limit:
        raise HTTPException(
            429,
            f"queued work limit: {active} runs queued or running, {new} more would pass "
            f"this key's limit of {limit}",
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )


class BodySizeLimit:
    """ASGI middleware: 413 for bodies above ``max_bytes`` (declared or streamed)."""

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            return await self._reject(send)
        seen = 0
        rejected = False

        async def counted_receive():
            # A streamed body that grows past the limit is answered here, at once; what
            # the app sends after that (its own error for the cut body) is dropped.
            nonlocal seen, rejected
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes and not rejected:
                    rejected = True
                    await self._reject(send)
                    raise _TooLarge()
            return message

        async def guarded_send(message):
            if not rejected:
                await send(message)

        try:
            await self.app(scope, counted_receive, guarded_send)
        except _TooLarge:
            pass

    async def _reject(self, send) -> None:
        body = json.dumps(
            {"detail": f"request body above the limit of {self.max_bytes} bytes"}
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})


class _TooLarge(Exception):
    pass
