"""Clean stops: Ctrl-C (SIGINT) and SIGTERM end a command like a good Unix citizen.

:func:`install` makes both signals raise :class:`Stopped` in the main thread, after
ending every process this one started (pool workers, the compile pool) except
multiprocessing's forkserver and resource tracker, which exit by themselves once this
process is gone. Pool workers ignore SIGINT (the forkserver starts in
:func:`sigint_ignored` and hands that on; :func:`ignore_sigint` in the workers), so a
Ctrl-C that reaches the whole process group prints nothing from them: their parent stops
them. The command then prints one line and exits ``128 + signal`` (130, 143), as shells
expect.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "STOP_SIGNALS",
    "Stopped",
    "ignore_sigint",
    "install",
    "restore",
    "received",
    "end_children",
    "sigint_ignored",
]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

_received: list[int] = []
_owner = [0]  # the process that installed the handlers


class Stopped(KeyboardInterrupt):
    """SIGINT or SIGTERM reached this process (a KeyboardInterrupt, so no ``except
    Exception`` swallows it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """``128 + signal``: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum

    @property
    def line(self) -> str:
        """The one line a stopped command prints."""
        return f"stopped by {signal.Signals(self.signum).name}"


def received() -> Stopped | None:
    """The first stop signal this process got since :func:`install`, else None."""
    return Stopped(_received[0]) if _received else None


def _helper_pids() -> set[int]:
    """multiprocessing's forkserver and resource tracker: they exit when this process does."""
    from multiprocessing import forkserver, resource_tracker

    pids = {
        getattr(forkserver._forkserver, "_forkserver_pid", None),
        getattr(resource_tracker._resource_tracker, "_pid", None),
    }
    return {pid for pid in pids if pid}


def end_children() -> None:
    """Terminate every descendant process except multiprocessing's helpers."""
    import psutil

    helpers = _helper_pids()
    try:
        children = psutil.Process().children(recursive=True)
    except psutil.Error:
        return
    for child in children:
        if child.pid not in helpers:
            try:
                child.terminate()
            except psutil.Error:
                pass


def _handle(signum: int, frame: Any) -> None:
    if os.getpid() != _owner[0]:  # a forked child that inherited it: Python's defaults
        default = signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL
        signal.signal(signum, default)
        signal.raise_signal(signum)
        return
    if not _received:
        _received.append(signum)
        end_children()
    raise Stopped(signum)


def install() -> dict[int, Any]:
    """Make SIGINT and SIGTERM raise :class:`Stopped` here; the previous handlers.

    Forgets any stop received before. Outside the main thread (where Python runs no
    signal handlers) it changes nothing and returns ``{}``.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    _owner[0] = os.getpid()
    _received.clear()
    return {sig: signal.signal(sig, _handle) for sig in STOP_SIGNALS}


def restore(previous: dict[int, Any]) -> None:
    """Put back the handlers :func:`install` returned."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored meanwhile (main thread only): a process started now inherits that."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def ignore_sigint() -> None:
    """For worker processes: a terminal's Ctrl-C is their parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
