"""HTTP limits on a real uvicorn server: header size and count, request line, slow clients."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from tests.support.loopback import NEW_CONNECTION, loopback
from tests.support.server_process import ServerProcess

pytestmark = pytest.mark.slow  # a real uvicorn server, raw sockets

HEADER_TIMEOUT_S = 1.0
BODY_TIMEOUT_S = 1.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    env = {"DDC_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S), "DDC_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S)}
    folder = tmp_path_factory.mktemp("http-limits")
    with ServerProcess(folder / "data", ["--workers", "1"], env=env) as srv:
        yield srv


def _raw(server: ServerProcess, request: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(request)
        answer = b""
        while chunk := sock.recv(65536):
            answer += chunk
        return answer


@pytest.mark.parametrize(
    "request_bytes, status",
    [
        (b"GET /v1/health HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (1 << 20) + b"\r\n\r\n", 431),
        (
            b"GET /v1/health HTTP/1.1\r\nHost: x\r\n"
            + b"".join(b"X-%d: 1\r\n" % i for i in range(20_000))
            + b"\r\n",
            431,
        ),
        (b"GET /v1/health?" + b"q" * 100_000 + b" HTTP/1.1\r\nHost: x\r\n\r\n", 414),
    ],
    ids=["1-MiB-header", "20000-headers", "100-kB-request-line"],
)
def test_oversized_requests_are_refused_before_the_app(server, request_bytes, status):
    try:
        answer = _raw(server, request_bytes)
    except ConnectionResetError:  # refused while the rest was still being sent
        return
    assert answer.startswith(b"HTTP/1.1 %d" % status), answer[:200]
    assert loopback.get(server.url + "/v1/health", headers=NEW_CONNECTION).status_code == 200


SLOW_STARTS = {  # what is sent at once, then the byte dripped (a header name, JSON space)
    "headers": (b"GET /v1/health HTTP/1.1\r\nHost: x\r\n", b"X"),
    "body": (
        b"POST /v1/runs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 1000\r\n\r\n{",
        b" ",
    ),
}


@pytest.mark.parametrize("part", sorted(SLOW_STARTS))
def test_slow_drip_connections_are_dropped_by_the_timeout(server, part):
    dropped: list[bytes] = []
    health: list[int] = []
    dripping = threading.Barrier(21)

    def drip() -> None:
        with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
            start, byte = SLOW_STARTS[part]
            sock.sendall(start)
            dripping.wait(timeout=30)
            try:
                for _ in range(200):  # a byte every 0.1 s: 20 s if never dropped
                    sock.sendall(byte)
                    time.sleep(0.1)
            except OSError:
                pass
            dropped.append(sock.recv(65536))

    threads = [threading.Thread(target=drip) for _ in range(20)]
    for thread in threads:
        thread.start()
    dripping.wait(timeout=30)  # all 20 connections hold a started request
    while any(thread.is_alive() for thread in threads):
        health.append(loopback.get(server.url + "/v1/health", headers=NEW_CONNECTION).status_code)
        time.sleep(0.05)
    for thread in threads:
        thread.join(timeout=60)
    assert health and set(health) == {200}
    assert len(dropped) == 20, dropped
    assert all(d.startswith(b"HTTP/1.1 408") and part.encode() in d for d in dropped), dropped
    assert loopback.get(server.url + "/v1/health", headers=NEW_CONNECTION).status_code == 200
