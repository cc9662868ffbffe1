"""One server per data dir: an exclusive ``flock`` on ``server.lock`` inside it.

Two servers on one store would each dispatch its queue and re-queue the other's running
runs at start, so runs would execute twice. The lock file holds the pid of the server
that has it; the operating system releases the lock when that process ends, however it
ends, so a crashed server never leaves a stale lock behind.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

__all__ = ["DataDirLock", "LOCK_NAME"]

LOCK_NAME = "server.lock"


class DataDirLock:
    """Hold the data dir ``folder`` for this process.

    Raises
    ------
    ValueError
        One line naming the folder and the pid of the server that holds it.
    """

    def __init__(self, folder: Path):
        self.path = Path(folder) / LOCK_NAME
        self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 32, 0).decode(errors="replace").strip() or "unknown"
            self.release()
            raise ValueError(
                f"data_dir: {folder} is in use by another ddc serve (pid {holder}); "
                f"give each server its own data dir"
            ) from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        """Let another server have the folder."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
