"""Run ``python -m ddc_cli ARGS`` on a real pseudo-terminal, as a user's shell would.

``pty.fork`` gives the child a session of its own with the terminal as its controlling
tty, so a ``\\x03`` written to the terminal is a real Ctrl-C: the line discipline sends
SIGINT to the whole foreground process group, the command's pool processes included.
"""

from __future__ import annotations

import os
import pty
import signal
import sys
import threading
import time
from pathlib import Path

import psutil

__all__ = ["Terminal", "descendants", "still_running"]

ROOT = Path(__file__).resolve().parents[2]


class Terminal:
    """``ddc ARGS`` on a pseudo-terminal; everything it writes collects in :attr:`text`."""

    def __init__(self, *args: str, cwd: Path | None = None, env: dict[str, str] | None = None):
        environment = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
        pid, fd = pty.fork()
        if pid == 0:  # the child: become the command
            if cwd is not None:
                os.chdir(cwd)
            os.execve(sys.executable, [sys.executable, "-m", "ddc_cli", *args], environment)
        self.pid, self.fd = pid, fd
        self._output = bytearray()
        self._exit_code: int | None = None
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self.fd, 4096)
            except OSError:  # EIO once the child side is closed
                return
            if not chunk:
                return
            self._output.extend(chunk)

    @property
    def text(self) -> str:
        """What the command wrote so far (stdout and stderr, as a terminal shows them)."""
        return self._output.decode(errors="replace")

    def wait_for(self, needle: str, timeout_s: float) -> bool:
        """Whether ``needle`` appeared within ``timeout_s`` (False early if the command ended)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if needle in self.text:
                return True
            if self.poll() is not None:
                return needle in self.text
            time.sleep(0.05)
        return False

    def ctrl_c(self) -> None:
        """Type Ctrl-C on the terminal."""
        os.write(self.fd, b"\x03")

    def signal(self, signum: int) -> None:
        """Send ``signum`` to the command alone (not its group), as ``kill`` or systemd do."""
        os.kill(self.pid, signum)

    def poll(self) -> int | None:
        """The exit code once the command ended (``128 + n`` if a signal ``n`` killed it)."""
        if self._exit_code is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                code = os.waitstatus_to_exitcode(status)
                self._exit_code = 128 - code if code < 0 else code
        return self._exit_code

    def wait(self, timeout_s: float) -> int | None:
        """The exit code, or None if the command still runs after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        return self.poll()

    def close(self) -> None:
        """Kill what is left of the command and its processes (a failed test's cleanup)."""
        if self.poll() is None:
            for child in descendants(self.pid):
                child.kill()
            os.kill(self.pid, signal.SIGKILL)
            self.wait(10)
        os.close(self.fd)

    def __enter__(self) -> Terminal:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def descendants(pid: int) -> list[psutil.Process]:
    """Every process below ``pid`` right now."""
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def still_running(processes: list[psutil.Process], timeout_s: float) -> list[int]:
    """The pids among ``processes`` still running (zombies count as gone) after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        alive = []
        for process in processes:
            try:
                if process.is_running() and process.status() != psutil.STATUS_ZOMBIE:
                    alive.append(process.pid)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)
