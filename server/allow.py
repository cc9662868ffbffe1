"""405 answers list every method of the path in ``Allow`` (RFC 9110, section 15.5.6).

Starlette answers 405 from the first route whose path matches, so a path served by two
routes (``GET`` and ``POST /v1/runs``) would name only one method.
"""

from __future__ import annotations

from starlette.routing import Match

__all__ = ["AllowAllMethods"]


class AllowAllMethods:
    """ASGI middleware: on a 405, set ``Allow`` to the union over the app's routes."""

    def __init__(self, app, routes_app):
        self.app = app
        self.routes_app = routes_app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def fixed_send(message):
            if message["type"] == "http.response.start" and message["status"] == 405:
                headers = [(k, v) for k, v in message.get("headers", []) if k != b"allow"]
                headers.append((b"allow", ", ".join(self._methods(scope)).encode()))
                message = {**message, "headers": headers}
            await send(message)
        await self.app(scope, receive, fixed_send)

    def _methods(self, scope) -> list[str]:
        methods: set[str] = set()
        for route in self.routes_app.routes:
            match, _ = route.matches({**scope, "method": "\0"})
            if match != Match.NONE:
                methods |= getattr(route, "methods", None) or set()
        return sorted(methods)
