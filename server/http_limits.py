"""HTTP limits below the app: request-line and header size, header count, slow clients.

uvicorn's httptools protocol (its default) takes any number and size of headers and
waits for them forever, so one client could hold memory with a 1 MiB header or a
connection with a header dripped one byte at a time. :func:`limited_protocol` makes a
subclass that answers 414 for a request line above ``max_request_line_bytes``, 431 for
more than ``max_headers`` headers or more than ``max_header_bytes`` of them, and 408 (then
closes) when a request's line and headers have not all arrived ``header_timeout_s`` after
its first byte (or after the connection opened), or its body ``body_timeout_s`` after its
headers (a body dripped one byte at a time; a connection whose answer has begun is only
closed). Body size is bounded by the body-size middleware (``server.limits``); an idle
keep-alive connection by uvicorn's own 5 s.
"""

from __future__ import annotations

from typing import Any

from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol

__all__ = ["limited_protocol", "http_protocol"]


class _LimitedHttpTools(HttpToolsProtocol):
    max_request_line_bytes = 8192
    max_header_bytes = 16384
    max_headers = 100
    header_timeout_s = 10.0
    body_timeout_s = 30.0

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._refused = False
        self._url_bytes = self._header_bytes = self._header_count = 0
        self._timer: Any = None
        self._arm(self.header_timeout_s, self._headers_too_slow)

    def connection_lost(self, exc: Exception | None) -> None:
        self._stop_timer()
        super().connection_lost(exc)

    def _arm(self, timeout_s: float, callback) -> None:
        self._timer = self.loop.call_later(timeout_s, callback)

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _refuse(self, status: int, message: str) -> None:
        self._refused = True
        self._stop_timer()
        body = message.encode("ascii")
        self.transport.write(
            STATUS_LINE[status]
            + b"content-type: text/plain; charset=utf-8\r\ncontent-length: "
            + str(len(body)).encode("ascii")
            + b"\r\nconnection: close\r\n\r\n"
            + body
        )
        self.transport.close()
        raise _Refused

    def _too_slow(self, what: str, timeout_s: float) -> None:
        self._timer = None
        if self.transport.is_closing():
            return
        if self.cycle is not None and self.cycle.response_started:
            self._refused = True
            self.transport.close()  # the app answers already: no room for a 408
            return
        try:
            self._refuse(408, f"request {what} not complete within {timeout_s:g} s")
        except _Refused:
            pass

    def _headers_too_slow(self) -> None:
        self._too_slow("headers", self.header_timeout_s)

    def _body_too_slow(self) -> None:
        self._too_slow("body", self.body_timeout_s)

    def data_received(self, data: bytes) -> None:
        if not self._refused:
            super().data_received(data)

    def send_400_response(self, msg: str) -> None:
        if not self._refused:  # a limit answered already (its exception stopped the parser)
            super().send_400_response(msg)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._url_bytes = self._header_bytes = self._header_count = 0
        if self._timer is None:
            self._arm(self.header_timeout_s, self._headers_too_slow)

    def on_url(self, url: bytes) -> None:
        self._url_bytes += len(url)
        if self._url_bytes > self.max_request_line_bytes:
            self._refuse(414, f"request target above {self.max_request_line_bytes} bytes")
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._header_count += 1
        self._header_bytes += len(name) + len(value) + 4
        if self._header_count > self.max_headers:
            self._refuse(431, f"more than {self.max_headers} request headers")
        if self._header_bytes > self.max_header_bytes:
            self._refuse(431, f"request headers above {self.max_header_bytes} bytes")
        super().on_header(name, value)

    def on_headers_complete(self) -> None:
        self._stop_timer()
        self._arm(self.body_timeout_s, self._body_too_slow)
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        self._stop_timer()
        super().on_message_complete()


class _Refused(Exception):
    """Stops the parser after a limit was answered."""


def limited_protocol(
    max_request_line_bytes: int,
    max_header_bytes: int,
    max_headers: int,
    header_timeout_s: float,
    body_timeout_s: float,
) -> type[HttpToolsProtocol]:
    """The uvicorn ``http`` protocol class with these limits."""
    return type(
        "LimitedHttpTools",
        (_LimitedHttpTools,),
        {
            "max_request_line_bytes": max_request_line_bytes,
            "max_header_bytes": max_header_bytes,
            "max_headers": max_headers,
            "header_timeout_s": header_timeout_s,
            "body_timeout_s": body_timeout_s,
        },
    )


def http_protocol(settings) -> type[HttpToolsProtocol]:
    """:func:`limited_protocol` with the limits of ``settings`` (``server.settings``)."""
    return limited_protocol(
        settings.max_request_line_bytes,
        settings.max_header_bytes,
        settings.max_headers,
        settings.header_timeout_s,
        settings.body_timeout_s,
    )
