"""Which web pages may open a dashboard websocket: its own, and allowed embedding hosts.

Browsers send an ``Origin`` header with every websocket handshake, and a page may open
a websocket to any host; without a check any page a student visits could drive the
dashboard (and submit runs). viser serves its page and its websocket on one port with
``websockets``; the raw connection, with the handshake request, is in its
``WebsockServer._live_connections`` when the server's connect callbacks run, before
any message of the client is read. :func:`install_origin_check` adds one such callback
that closes a refused connection (code 1008) there, so it never becomes a client.

A handshake without ``Origin`` does not come from a browser page (a script or a test
client) and is let through: such a client could send any header it liked anyway.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from urllib.parse import urlsplit

import viser

__all__ = ["OriginPolicy", "install_origin_check", "normalize_origin"]

log = logging.getLogger(__name__)


def normalize_origin(origin: str) -> str:
    """``scheme://host[:port]`` in lower case; ValueError naming ``--allow-origin``."""
    parts = urlsplit(origin.strip().lower())
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ValueError(f"allow_origin: must look like https://host[:port], got {origin!r}")
    if parts.path not in ("", "/") or parts.query:
        raise ValueError(f"allow_origin: an origin has no path, got {origin!r}")
    return f"{parts.scheme}://{parts.netloc}"


class OriginPolicy:
    """Accepts the dashboard's own origin and the ``allowed`` ones.

    Parameters
    ----------
    allowed : iterable of str
        Origins of pages allowed to embed the dashboard, e.g. ``https://lms.example.edu``.
    """

    def __init__(self, allowed: Iterable[str] = ()):
        self.allowed = frozenset(normalize_origin(o) for o in allowed)
        self.refused = 0

    def allows(self, origin: str | None, host: str | None) -> bool:
        """Whether a handshake with ``Origin: origin`` to ``Host: host`` may connect."""
        if origin is None:
            return True
        parts = urlsplit(origin.lower())
        if host is not None and parts.netloc == host.lower():
            return True
        return f"{parts.scheme}://{parts.netloc}" in self.allowed


def install_origin_check(
    server: viser.ViserServer, policy: OriginPolicy, refused: set[int]
) -> None:
    """Close websocket connections of ``server`` whose Origin ``policy`` refuses.

    The ids of refused clients are added to ``refused`` (so that a session is never
    built for one whose camera message was already buffered).
    """
    websock = server._websock_server

    @websock.on_client_connect
    async def _check(conn) -> None:
        connection = websock._live_connections.get(conn.client_id)
        if connection is None or connection.request is None:
            return
        headers = connection.request.headers
        origin, host = headers.get("Origin"), headers.get("Host")
        if policy.allows(origin, host):
            return
        refused.add(conn.client_id)
        policy.refused += 1
        log.warning("websocket from origin %r refused (host %r)", origin, host)
        await connection.close(1008, "origin not allowed")
