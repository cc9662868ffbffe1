"""HTTP limits on a real uvicorn server: header size and count, request line, slow clients."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import pytest

from tests.support.server_process import ServerProcess

pytestmark = pytest.mark.slow  # a real uvicorn server, raw sockets

HEADER_TIMEOUT_S = 1.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    env = {"DDC_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S)}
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
    assert httpx.get(server.url + "/v1/health").status_code == 200


def test_slow_drip_connections_are_dropped_by_the_header_timeout(server):
    dropped: list[bytes] = []

    def drip() -> None:
        with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
            sock.sendall(b"GET /v1/health HTTP/1.1\r\nHost: x\r\n")
            try:
                for _ in range(200):  # a header byte every 0.1 s: 20 s if never dropped
                    sock.sendall(b"X")
                    time.sleep(0.1)
            except OSError:
                pass
            dropped.append(sock.recv(65536))

    threads = [threading.Thread(target=drip) for _ in range(20)]
    for thread in threads:
        thread.start()
    assert httpx.get(server.url + "/v1/health", timeout=30).status_code == 200
    for thread in threads:
        thread.join(timeout=60)
    assert len(dropped) == 20 and all(d.startswith(b"HTTP/1.1 408") for d in dropped), dropped
