"""Every use of viser's private internals, in one place.

viser has no public API for what the dashboard needs here: the uuid that names a GUI
element in the page (the page script finds elements by it), the raw websocket
connections with their handshake request (the Origin check), a message handed to a
connection as if the client had sent it (connecting at the handshake), the camera
message's class and the tab icons' SVG. Each function below is one such touchpoint;
``tests/web/test_viser_private.py`` checks every one against the installed viser, so
that a viser release that changed one fails there, loudly, and ``pyproject.toml`` pins
viser to the releases those tests have passed on.
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

import viser
from viser._icons import svg_from_icon as _svg_from_icon
from viser._messages import ViewerCameraMessage

__all__ = [
    "ViewerCameraMessage",
    "element_uuid",
    "icon_svg",
    "on_websocket_connect",
    "raw_connection",
    "hand_message",
]


def element_uuid(handle: Any) -> str:
    """The id of a GUI element, as the page knows it (its label's ``for``)."""
    return str(handle._impl.uuid)


def icon_svg(icon: Any) -> str:
    """The SVG text of a tabler icon, a ``viser.Icon`` (viser reads it from a zip file
    on first use)."""
    return _svg_from_icon(icon)


def on_websocket_connect(
    server: viser.ViserServer, callback: Callable[[Any], Coroutine[Any, Any, None]]
) -> None:
    """Run ``callback(conn)`` at each websocket handshake, before any client message
    is read; callbacks run in the order they were added."""
    server._websock_server.on_client_connect(callback)


def raw_connection(server: viser.ViserServer, client_id: int) -> Any:
    """The ``websockets`` connection of ``client_id`` (``.request.headers``,
    ``.close(code, reason)``), or None when viser holds none."""
    return server._websock_server._live_connections.get(client_id)


async def hand_message(conn: Any, message: Any) -> None:
    """Handle ``message`` as if the client of ``conn`` had sent it."""
    await conn._handle_incoming_message(conn.client_id, message)
