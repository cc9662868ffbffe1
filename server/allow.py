"""405 answers list every method of the path in ``Allow`` (RFC 9110, section 15.5.6).

Starlette answers 405 from the first route whose path matches, so a path served by two
routes (``GET`` and ``POST /v1/runs``) would name only one method. The methods come
from the app's OpenAPI document, which lists each path's operations.
"""

from __future__ import annotations

import re

__all__ = ["AllowAllMethods"]


class AllowAllMethods:
    """ASGI middleware: on a 405, set ``Allow`` to every documented method of the path."""

    def __init__(self, app, routes_app):
        self.app = app
        self.routes_app = routes_app
        self._paths: list[tuple[re.Pattern, list[str]]] | None = None

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def fixed_send(message):
            if message["type"] == "http.response.start" and message["status"] == 405:
                headers = [(k, v) for k, v in message.get("headers", []) if k != b"allow"]
                headers.append((b"allow", ", ".join(self.methods(scope["path"])).encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, fixed_send)

    def methods(self, path: str) -> list[str]:
        """The documented methods of ``path``, sorted."""
        if self._paths is None:
            self._paths = [
                (
                    re.compile("^" + re.sub(r"\\{[^/]+?\\}", "[^/]+", re.escape(template)) + "$"),
                    sorted(m.upper() for m in item),
                )
                for template, item in self.routes_app.openapi()["paths"].items()
            ]
        found: set[str] = set()
        for pattern, methods in self._paths:
            if pattern.match(path):
                found.update(methods)
        return sorted(found)
