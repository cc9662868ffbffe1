"""Which websocket handshakes may become a dashboard client: by ``Host`` and ``Origin``.

Browsers send an ``Origin`` header with every websocket handshake, and a page may open
a websocket to any host; without a check any page a student visits could drive the
dashboard (and submit runs). A check of ``Origin`` against ``Host`` alone is not
enough: with DNS rebinding a foreign page's name resolves to the dashboard's address,
and then its ``Host`` and ``Origin`` agree (``rebind.example:8080``). So both are
compared with the names the dashboard serves: the address it is bound to (for a
wildcard bind: loopback, the machine's host names and addresses) on its port, and the
``--allow-origin`` origins. The check fails closed: no connection, no request or no
``Host`` header means refused. A handshake without ``Origin`` (not from a browser page:
a script or a test client, which could send any header it liked) is let through when
its ``Host`` is served.

:func:`install_origin_check` runs at viser's websocket handshake, when the raw
connection with its request is at hand and before any client message is read, and
closes a refused connection with code 1008, so it never becomes a client.
"""

from __future__ import annotations

import logging
import socket
from collections.abc import Iterable
from urllib.parse import urlsplit

import viser

from .viser_private import on_websocket_connect, raw_connection

__all__ = ["OriginPolicy", "install_origin_check", "normalize_origin", "served_names"]

log = logging.getLogger(__name__)

_DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}
_LOOPBACK = frozenset({"127.0.0.1", "localhost", "::1"})


def normalize_origin(origin: str) -> str:
    """``scheme://host[:port]`` in lower case; ValueError naming ``--allow-origin``."""
    parts = urlsplit(origin.strip().lower())
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ValueError(f"allow_origin: must look like https://host[:port], got {origin!r}")
    if parts.path not in ("", "/") or parts.query:
        raise ValueError(f"allow_origin: an origin has no path, got {origin!r}")
    return f"{parts.scheme}://{parts.netloc}"


def served_names(host: str) -> frozenset[str]:
    """The host names a server bound to ``host`` is reached by, in lower case."""
    host = host.strip().lower().strip("[]")
    if host not in ("", "0.0.0.0", "::"):
        return frozenset({host} | (_LOOPBACK if host in _LOOPBACK else set()))
    names = set(_LOOPBACK)
    for name in (socket.gethostname(), socket.getfqdn()):
        names.add(name.lower())
        try:
            names.update(socket.gethostbyname_ex(name)[2])
        except OSError:
            pass
    return frozenset(names)


def _host_port(netloc: str, scheme: str | None = None) -> tuple[str, int | None] | None:
    """(host name, port) of ``host[:port]``; the scheme's port when none is written."""
    try:
        parts = urlsplit(f"//{netloc.strip().lower()}")
        port = parts.port
    except ValueError:
        return None
    if not parts.hostname:
        return None
    return parts.hostname, port if port is not None else _DEFAULT_PORTS.get(scheme or "")


def _origin_key(origin: str) -> tuple[str, str, int | None] | None:
    """(scheme, host name, port) of an http(s) origin, None for anything else."""
    parts = urlsplit(origin.strip().lower())
    target = _host_port(parts.netloc, parts.scheme)
    if parts.scheme not in ("http", "https") or target is None:
        return None
    return (parts.scheme, *target)


class OriginPolicy:
    """Accepts handshakes to a name the dashboard serves, from its own pages or the
    ``allowed`` origins.

    Parameters
    ----------
    allowed : iterable of str
        Origins of pages allowed to embed the dashboard, e.g. ``https://lms.example.edu``
        (a proxy under that name may also forward it as ``Host``).
    """

    def __init__(self, allowed: Iterable[str] = ()):
        keys = (_origin_key(normalize_origin(o)) for o in allowed)
        self.allowed = frozenset(key for key in keys if key is not None)
        self.names: frozenset[str] = frozenset()
        self.port: int | None = None
        self.refused = 0

    def serve(self, host: str, port: int) -> None:
        """Name the address the dashboard is bound to (``host`` may be a wildcard)."""
        self.names, self.port = served_names(host), port

    def _served(self, name: str, port: int | None) -> bool:
        return (name in self.names and port == self.port) or any(
            (name, port) == (h, p) for _, h, p in self.allowed
        )

    def allows(self, origin: str | None, host: str | None) -> bool:
        """Whether a handshake with ``Origin: origin`` to ``Host: host`` may connect."""
        target = _host_port(host) if host else None
        if target is None:
            return False
        name, port = target
        ports = (port,) if port is not None else (80, 443)  # no port: the scheme's
        if not any(self._served(name, p) for p in ports):
            return False
        if origin is None:
            return True
        key = _origin_key(origin)
        if key is None:
            return False
        _, name, port = key
        return (name in self.names and port == self.port) or key in self.allowed


def install_origin_check(
    server: viser.ViserServer, policy: OriginPolicy, refused: set[int]
) -> None:
    """Close websocket connections of ``server`` whose handshake ``policy`` refuses.

    The ids of refused clients are added to ``refused`` (so that a session is never
    built for one whose camera message was already buffered).
    """

    async def _check(conn) -> None:
        connection = raw_connection(server, conn.client_id)
        request = getattr(connection, "request", None)
        headers = request.headers if request is not None else {}
        origin, host = headers.get("Origin"), headers.get("Host")
        if request is not None and policy.allows(origin, host):
            return
        refused.add(conn.client_id)
        policy.refused += 1
        log.warning("websocket refused: origin %r, host %r", origin, host)
        if connection is not None:
            await connection.close(1008, "origin not allowed")

    on_websocket_connect(server, _check)
