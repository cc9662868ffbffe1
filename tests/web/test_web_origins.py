"""The websocket handshake check: Host and Origin against the names the dashboard serves."""

import base64
import os
import socket
import time

import pytest
import viser

from web.app import Dashboard
from web.origins import OriginPolicy, served_names


def policy(host="127.0.0.1", port=8080, allowed=()):
    p = OriginPolicy(allowed)
    p.serve(host, port)
    return p


def test_own_pages_and_allowed_origins_pass_to_a_served_host():
    p = policy(allowed=["https://lms.example.edu"])
    assert p.allows("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert p.allows("http://localhost:8080", "localhost:8080")
    assert p.allows("https://lms.example.edu", "127.0.0.1:8080")
    assert p.allows("https://lms.example.edu", "lms.example.edu")  # a proxy keeping Host
    assert p.allows(None, "127.0.0.1:8080")  # a script, not a browser page


@pytest.mark.parametrize(
    "origin, host",
    [
        ("http://rebind.example:8080", "rebind.example:8080"),  # DNS rebinding
        ("https://evil.example.com", "127.0.0.1:8080"),
        ("http://127.0.0.1:9999", "127.0.0.1:8080"),  # another local port's page
        ("http://127.0.0.1:8080", "127.0.0.1:9999"),
        ("null", "127.0.0.1:8080"),
        (None, "rebind.example:8080"),
        ("http://127.0.0.1:8080", None),  # no Host: refused
        ("http://127.0.0.1:8080", ""),
        ("http://127.0.0.1:8080", "127.0.0.1:notaport"),
    ],
)
def test_foreign_names_and_missing_hosts_are_refused(origin, host):
    assert not policy(allowed=["https://lms.example.edu"]).allows(origin, host)


def test_a_wildcard_bind_serves_loopback_and_the_machines_names_only():
    names = served_names("0.0.0.0")
    assert {"127.0.0.1", "localhost", socket.gethostname().lower()} <= names
    assert "rebind.example" not in names
    assert served_names("10.1.2.3") == {"10.1.2.3"}


def handshake(port: int, headers: dict[str, str], listen_s: float = 3.0) -> bytes:
    """A websocket handshake written by hand (any Host, or none), and what comes back
    until the server closes or ``listen_s`` passes: the HTTP answer and any frames."""
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [
        "GET / HTTP/1.1",
        *(f"{name}: {value}" for name, value in headers.items()),
        "Upgrade: websocket",
        "Connection: Upgrade",
        f"Sec-WebSocket-Key: {key}",
        "Sec-WebSocket-Version: 13",
        f"Sec-WebSocket-Protocol: viser-v{viser.__version__}",
    ]
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        received = sock.recv(65536)  # the answer comes, however loaded the machine
        end = time.monotonic() + listen_s
        sock.settimeout(0.5)
        while received and time.monotonic() < end:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                continue
            if not chunk:
                break
            received += chunk
    return received


def close_code(received: bytes) -> int | None:
    """The code of the close frame that follows the 101 answer, if any."""
    head, _, frames = received.partition(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 101") or len(frames) < 4 or frames[0] != 0x88:
        return None
    return int.from_bytes(frames[2:4], "big")


def test_a_dns_rebinding_websocket_is_closed_with_1008_and_a_missing_host_refused():
    d = Dashboard("127.0.0.1", 0)
    try:
        rebind = f"rebind.example:{d.port}"
        got = handshake(d.port, {"Host": rebind, "Origin": f"http://{rebind}"})
        assert close_code(got) == 1008, got[:300]
        got = handshake(d.port, {"Origin": f"http://127.0.0.1:{d.port}"})  # no Host
        assert not got.startswith(b"HTTP/1.1 101") or close_code(got) == 1008, got[:300]
        assert not d.sessions and d.origin_policy.refused >= 1
        # The same handshake to the served name becomes a client.
        own = f"127.0.0.1:{d.port}"
        got = handshake(d.port, {"Host": own, "Origin": f"http://{own}"})
        assert got.startswith(b"HTTP/1.1 101") and close_code(got) is None
    finally:
        d.stop()
