"""A headless viser client that speaks the websocket protocol: for tests and benchmarks.

It connects like a browser tab (subprotocol ``viser-v<version>``), sends the camera
message a browser sends once its 3D view is drawn (unless told not to), decodes every
frame the server sends (zstd-compressed msgpack plus raw buffers), remembers the GUI
elements by label, can move a GUI input as a user would and report the page as the
dashboard's page script does. It renders nothing. :func:`launch_chromium`
starts the real browser the browser test and the benchmark use.
"""

from __future__ import annotations

import json
import threading
import time

import msgspec
import numpy as np
import viser
import zstandard
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

__all__ = [
    "ProbeClient",
    "CHROMIUM_ARGS",
    "decode_frame",
    "launch_chromium",
    "minimize",
    "newest_session",
    "wait_until",
]


def wait_until(
    predicate, timeout_s: float = 30.0, what: str = "condition", interval_s: float = 0.02
) -> None:
    """Poll ``predicate`` every ``interval_s`` until it is true; TimeoutError naming
    ``what`` after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(interval_s)
    raise TimeoutError(f"{what} not reached within {timeout_s} s")


def decode_frame(raw: bytes, zstd: zstandard.ZstdDecompressor) -> list[dict]:
    """The messages of one websocket frame from a viser server, numpy arrays in place.

    The frame: decompressed and compressed msgpack sizes (8 bytes each, little-endian),
    the zstd-compressed msgpack, then the arrays' raw bytes, each 8-byte aligned, that
    ``{"__binary_index": i, "dtype": ...}`` placeholders in the messages point at.
    """
    inner_len = int.from_bytes(raw[:8], "little")
    packed_len = int.from_bytes(raw[8:16], "little")
    batch = msgspec.msgpack.decode(
        zstd.decompress(raw[16 : 16 + packed_len], max_output_size=inner_len)
    )
    buffers, offset = [], 16 + packed_len
    for length in batch.get("binaryBufferLengths", ()):
        offset += (8 - offset % 8) % 8
        buffers.append(raw[offset : offset + length])
        offset += length

    def resolve(value):
        if isinstance(value, dict):
            if "__binary_index" in value:
                return np.frombuffer(buffers[value["__binary_index"]], dtype=value["dtype"])
            return {k: resolve(v) for k, v in value.items()}
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return value

    return [resolve(message) for message in batch["messages"]] if buffers else batch["messages"]


def newest_session(dashboard):
    """The dashboard's newest session, once one is registered (a tab may get its panel
    first)."""
    wait_until(lambda: dashboard.sessions, what="session")
    return dashboard.sessions[max(dashboard.sessions)]


class ProbeClient:
    """One fake browser tab on a viser server.

    Parameters
    ----------
    url : str
        ``ws://host:port``.
    on_message : callable, optional
        Called as ``on_message(message_dict, received_perf_counter)`` for every decoded
        server message, from the receiving thread.
    origin : str, optional
        The ``Origin`` header to send, as a browser page at that origin would.
    send_camera : bool
        Send a browser's first camera message at once (False: as a browser whose
        3D view has not drawn yet).

    Attributes
    ----------
    gui : dict
        GUI element label -> uuid, for every element created for this client.
    content : dict
        uuid -> last markdown text of markdown elements.
    frames : list of float
        ``time.perf_counter()`` of each websocket frame received.
    """

    def __init__(
        self, url: str, on_message=None, origin: str | None = None, send_camera: bool = True
    ):
        self.gui: dict[str, str] = {}
        self.content: dict[str, str] = {}
        self.frames: list[float] = []
        self.on_message = on_message
        self._lock = threading.Lock()
        self._zstd = zstandard.ZstdDecompressor()
        self._ws = connect(
            url,
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            open_timeout=60,  # a liveness bound: a loaded dashboard answers late
            origin=origin,
        )
        self.closed = threading.Event()
        self.close_code: int | None = None
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()
        try:
            if send_camera:
                self.send_camera()
        except ConnectionClosed:  # refused at once (e.g. its Origin): see close_code
            pass

    def send(self, message: dict) -> None:
        """Send one client message, e.g. ``{"type": "GuiUpdateMessage", ...}``."""
        self._ws.send(msgspec.msgpack.encode(message))

    def send_camera(self) -> None:
        """The camera message a browser sends on load (connects the client)."""
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": (1.0, 0.0, 0.0, 0.0),
                "position": (0.0, -3.0, 1.0),
                "fov": 1.0,
                "near": 0.01,
                "far": 100.0,
                "image_height": 720,
                "image_width": 1280,
                "look_at": (0.0, 0.0, 0.0),
                "up_direction": (0.0, 0.0, 1.0),
            }
        )

    def set_value(self, label: str, value) -> float:
        """Move the GUI input labelled ``label`` to ``value``; returns the send time."""
        uuid = self.wait_for_gui(label)
        sent = time.perf_counter()
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
        return sent

    def report_page(
        self, renderer: str, width: int = 1366, height: int = 768, href: str = "http://127.0.0.1/"
    ) -> float:
        """Report the page as the dashboard's page script does (``web.bridge``)."""
        payload = {"href": href, "width": width, "height": height, "renderer": renderer}
        return self.set_value("ddc client", f"{json.dumps(payload)} #{time.time()}")

    def wait_for_gui(self, label: str, timeout_s: float = 15.0) -> str:
        """The uuid of the GUI element labelled ``label``, once it has arrived."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                if label in self.gui:
                    return self.gui[label]
            time.sleep(0.02)
        raise TimeoutError(f"no GUI element labelled {label!r} within {timeout_s} s")

    def markdown_containing(self, text: str) -> str | None:
        """The present content of a markdown element that contains ``text``, if any."""
        with self._lock:
            return next((c for c in self.content.values() if text in c), None)

    def wait_for_markdown(self, text: str, timeout_s: float = 15.0) -> str:
        """Wait until some markdown element contains ``text``; returns its content."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            found = self.markdown_containing(text)
            if found is not None:
                return found
            time.sleep(0.02)
        raise TimeoutError(f"no markdown containing {text!r} within {timeout_s} s")

    def close(self) -> None:
        """Disconnect."""
        self._ws.close()
        self._thread.join(timeout=5)

    def _receive(self) -> None:
        try:
            for raw in self._ws:
                now = time.perf_counter()
                messages = decode_frame(raw, self._zstd)
                self.frames.append(now)
                for message in messages:
                    self._track(message)
                    if self.on_message is not None:
                        self.on_message(message, now)
        except Exception:  # connection closed or server gone: the probe just ends
            pass
        finally:
            self.close_code = self._ws.close_code
            self.closed.set()

    def _track(self, message: dict) -> None:
        kind = message.get("type", "")
        props = message.get("props")
        with self._lock:
            if isinstance(props, dict) and "label" in props and "uuid" in message:
                self.gui.setdefault(props["label"], message["uuid"])
            if kind == "GuiMarkdownMessage":
                self.content[message["uuid"]] = props.get("_markdown", "")
            elif kind == "GuiUpdateMessage" and message.get("uuid") in self.content:
                updates = message.get("updates", {})
                if "_markdown" in updates:
                    self.content[message["uuid"]] = updates["_markdown"]


CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def launch_chromium(playwright):
    """Debian's chromium, headless, with software GL (Playwright's own builds are not
    used: they cannot be downloaded here). Raises FileNotFoundError without chromium."""
    import shutil

    path = shutil.which("chromium")
    if path is None:
        raise FileNotFoundError("chromium: not installed (apt-get install -y chromium)")
    return playwright.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)


def minimize(page, minimized: bool = True) -> None:
    """Minimize the window of the Playwright ``page`` (or restore it): chromium then
    draws no frames for it, as for a student's window behind another, while its
    websocket and scripts go on. Restore a page before acting on it: an ordinary click
    waits for animation frames."""
    cdp = page.context.new_cdp_session(page)
    try:
        window = cdp.send("Browser.getWindowForTarget")["windowId"]
        state = "minimized" if minimized else "normal"
        cdp.send("Browser.setWindowBounds", {"windowId": window, "bounds": {"windowState": state}})
    finally:
        cdp.detach()
