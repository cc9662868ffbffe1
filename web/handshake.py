"""Start a tab's session at its websocket handshake, not after its first WebGL frame.

viser counts a client as connected (and calls ``on_client_connect``) at the first
camera message the client sends. A browser sends it only once its 3D view is set up
and has drawn: in software GL (SwiftShader, llvmpipe) on a lab PC that takes seconds,
and with several tabs opening together tens of seconds, all without readouts.

:func:`install_connect_at_handshake` hands every accepted connection a stand-in camera
message the moment its handshake completes. viser then builds the client's handle
and runs the connect callbacks at once, so the session's panel and scene are on
their way while the browser still sets up WebGL. Nothing is sent to the browser for
it: it only fills viser's server-side camera state until the browser's own camera
messages replace it, and it fills it with the server's initial camera, which is
where the browser's camera starts. That matters: viser's camera setters move from
that state (setting ``position`` shifts ``look_at`` by the same offset) and skip a
value equal to it, so a stand-in anywhere else would point the browser's camera
away from the scene. Connections the Origin check refused (their id in ``refused``)
are left alone.
"""

from __future__ import annotations

import numpy as np
import viser
import viser.transforms as tf

from .viser_private import ViewerCameraMessage, hand_message, on_websocket_connect

__all__ = ["install_connect_at_handshake", "stand_in_camera"]


def stand_in_camera(server: viser.ViserServer) -> ViewerCameraMessage:
    """The camera message of a browser whose camera is still at ``server``'s initial
    camera (the browser's 3D view has not reported yet)."""
    initial = server.initial_camera
    position, look_at = np.asarray(initial.position), np.asarray(initial.look_at)
    up = np.asarray(initial.up if initial.up is not None else (0.0, 0.0, 1.0))
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    down = -(up - (up @ forward) * forward)
    down /= np.linalg.norm(down)
    # OpenCV convention, as viser's: the camera looks along +z with +y down.
    rotation = np.column_stack([np.cross(down, forward), down, forward])
    wxyz = tf.SO3.from_matrix(rotation).wxyz
    w, x, y, z = (float(v) for v in wxyz)
    return ViewerCameraMessage(
        wxyz=(w, x, y, z),
        position=_vec3(position),
        fov=float(initial.fov),
        near=float(initial.near),
        far=float(initial.far),
        image_height=768,
        image_width=1366,
        look_at=_vec3(look_at),
        up_direction=_vec3(up),
    )


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def install_connect_at_handshake(server: viser.ViserServer, refused: set[int]) -> None:
    """Connect each accepted client of ``server`` at its handshake.

    Install it after :func:`web.origins.install_origin_check`: viser runs the
    handshake callbacks in order, so a refused connection is in ``refused`` by then.
    """

    async def _connect_now(conn) -> None:
        if conn.client_id not in refused:
            await hand_message(conn, stand_in_camera(server))

    on_websocket_connect(server, _connect_now)
