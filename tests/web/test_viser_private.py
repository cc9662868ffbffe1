"""One test per private viser internal the dashboard uses (``web.viser_private``).

Each fails loudly on a viser release that changed the touchpoint; ``pyproject.toml``
pins viser to the releases these tests have passed on.
"""

import asyncio

import pytest
import viser

from tests.support.dashboard_probe import ProbeClient, wait_until
from web import viser_private


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def url(server) -> str:
    return f"ws://127.0.0.1:{server.get_port()}"


def test_element_uuid_is_the_id_the_page_gets(server):
    handles = []
    server.on_client_connect(lambda client: handles.append(client.gui.add_text("box", "x")))
    probe = ProbeClient(url(server))
    try:
        wait_until(lambda: handles, what="client connected")
        assert probe.wait_for_gui("box") == viser_private.element_uuid(handles[0])
    finally:
        probe.close()


def test_icon_svg_reads_a_tabler_icon():
    svg = viser_private.icon_svg(viser.Icon.CHART_LINE)
    assert svg.lstrip().startswith("<svg") and "</svg>" in svg


def test_websocket_connect_callbacks_see_the_raw_connection_and_its_request(server):
    seen = []

    async def at_handshake(conn):
        raw = viser_private.raw_connection(server, conn.client_id)
        seen.append((conn.client_id, raw.request.headers.get("Host"), raw.request.path))

    viser_private.on_websocket_connect(server, at_handshake)
    probe = ProbeClient(url(server), send_camera=False)
    try:
        wait_until(lambda: seen, what="handshake callback")
        client_id, host, path = seen[0]
        assert isinstance(client_id, int) and host == f"127.0.0.1:{server.get_port()}"
        assert path == "/"
        assert viser_private.raw_connection(server, -1) is None
    finally:
        probe.close()


def test_raw_connection_close_sends_the_code(server):
    async def refuse(conn):
        await viser_private.raw_connection(server, conn.client_id).close(1008, "no")

    viser_private.on_websocket_connect(server, refuse)
    probe = ProbeClient(url(server), send_camera=False)
    assert probe.closed.wait(20) and probe.close_code == 1008


def test_a_handed_camera_message_connects_the_client(server):
    from web.handshake import stand_in_camera

    connected = []
    server.on_client_connect(lambda client: connected.append(client.client_id))

    async def hand(conn):
        message = stand_in_camera(server)
        assert isinstance(message, viser_private.ViewerCameraMessage)
        await viser_private.hand_message(conn, message)

    viser_private.on_websocket_connect(server, hand)
    probe = ProbeClient(url(server), send_camera=False)  # as a browser not drawn yet
    try:
        wait_until(lambda: connected, what="client connected by the handed message")
        client = server.get_clients()[connected[0]]
        assert tuple(client.camera.position) == pytest.approx(tuple(server.initial_camera.position))
    finally:
        probe.close()


def test_the_adapter_is_the_only_importer_of_private_viser():
    from pathlib import Path

    web = Path(viser_private.__file__).parent
    for path in web.glob("*.py"):
        if path.name == "viser_private.py":
            continue
        text = path.read_text()
        for private in ("viser._", "._impl", "_websock_server", "_live_connections"):
            assert private not in text, f"{path.name} uses {private}"
    assert asyncio.iscoroutinefunction(viser_private.hand_message)
