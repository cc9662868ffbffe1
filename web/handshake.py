"""Start a tab's session at its websocket handshake, not after its first WebGL frame.

viser counts a client as connected (and calls ``on_client_connect``) at the first
camera message the client sends. A browser sends it only once its 3D view is set up
and has drawn: in software GL (SwiftShader, llvmpipe) on a lab PC that takes seconds,
and with several tabs opening together tens of seconds, all without readouts.

:func:`install_connect_at_handshake` hands every accepted connection a stand-in camera
message the moment its handshake completes. viser then builds the client's handle
and runs the connect callbacks at once, so the session's panel and scene are on
their way while the browser still sets up WebGL. The stand-in only fills viser's
server-side camera state (which the dashboard never reads before the browser's own
camera messages replace it); nothing is sent to the browser for it. Connections the
Origin check refused (their id in ``refused``) are left alone.
"""

from __future__ import annotations

import viser
from viser._messages import ViewerCameraMessage

__all__ = ["STAND_IN_CAMERA", "install_connect_at_handshake"]

# Where viser's server-side camera state starts until the browser's own message comes.
STAND_IN_CAMERA = ViewerCameraMessage(
    wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, -3.0, 1.0), fov=1.0, near=0.01, far=100.0,
    image_height=720, image_width=1280, look_at=(0.0, 0.0, 0.0),
    up_direction=(0.0, 0.0, 1.0))


def install_connect_at_handshake(server: viser.ViserServer, refused: set[int]) -> None:
    """Connect each accepted client of ``server`` at its handshake.

    Install it after :func:`web.origins.install_origin_check`: viser runs the
    handshake callbacks in order, so a refused connection is in ``refused`` by then.
    """

    @server._websock_server.on_client_connect
    async def _connect_now(conn) -> None:
        if conn.client_id not in refused:
            await conn._handle_incoming_message(conn.client_id, STAND_IN_CAMERA)
