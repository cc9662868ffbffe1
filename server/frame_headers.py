"""No framing: every answer (the API, ``/docs``, ``/openapi.json``) forbids being framed.

``X-Frame-Options: DENY`` for older browsers and ``Content-Security-Policy:
frame-ancestors 'none'`` for current ones, so no other site can put ``/docs`` (which
holds a typed-in key) in an invisible frame and click for the user. A plain ASGI
middleware: it adds two headers to each response start and nothing else.
"""

from __future__ import annotations

__all__ = ["NoFraming", "FRAME_HEADERS"]

FRAME_HEADERS = [
    (b"x-frame-options", b"DENY"),
    (b"content-security-policy", b"frame-ancestors 'none'"),
]


class NoFraming:
    """ASGI middleware adding :data:`FRAME_HEADERS` to every HTTP response."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def framed_send(message):
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *FRAME_HEADERS]}
            await send(message)

        return await self.app(scope, receive, framed_send)
