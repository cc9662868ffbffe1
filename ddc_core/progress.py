"""Progress of long commands, on a terminal or off one.

On a terminal (``--progress bar``, the ``auto`` choice there) a bar redrawn in place with
the fraction done, the time so far and an ETA; off one (``plain``, the ``auto`` choice
when stderr is a file or a pipe) one line at most every :data:`PLAIN_PERIOD_S`, so a log
or a CI job shows the work is alive without filling up; ``none`` prints nothing.
"""

from __future__ import annotations

import argparse
import time
from typing import TextIO

__all__ = ["MODES", "PLAIN_PERIOD_S", "Progress", "add_progress_arg", "format_duration"]

MODES = ("auto", "bar", "plain", "none")
PLAIN_PERIOD_S = 5.0
BAR_PERIOD_S = 0.1
BAR_WIDTH = 30


def add_progress_arg(p: argparse.ArgumentParser) -> None:
    """The ``--progress`` flag, and ``--no-progress`` for ``--progress none``."""
    p.add_argument(
        "--progress",
        choices=MODES,
        default="auto",
        help="auto: a bar with ETA on a terminal, else a line every few seconds; none: silent",
    )
    p.add_argument(
        "--no-progress",
        dest="progress",
        action="store_const",
        const="none",
        help="the same as --progress none",
    )


def format_duration(seconds: float) -> str:
    """``42 s``, ``3 min 05 s``, ``1 h 02 min``."""
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class Progress:
    """A progress display on ``stream``: call it with the fraction done (0..1).

    Parameters
    ----------
    stream : text stream
        Usually ``sys.stderr``.
    mode : {"auto", "bar", "plain", "none"}
        ``auto`` is ``bar`` when ``stream`` is a terminal, else ``plain``.
    label : str
        What is in progress (``simulate``, ``reproduce``).
    """

    def __init__(self, stream: TextIO, mode: str = "auto", label: str = ""):
        if mode not in MODES:
            raise ValueError(f"--progress: must be one of {', '.join(MODES)}, got {mode!r}")
        if mode == "auto":
            mode = "bar" if stream.isatty() else "plain"
        self.stream, self.mode, self.label = stream, mode, label
        self.start_s = time.monotonic()
        self.last_s = float("-inf")
        self.open_line = False
        self.finished = False

    def __call__(self, fraction: float) -> None:
        if self.mode == "none" or self.finished:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        now = time.monotonic()
        period = BAR_PERIOD_S if self.mode == "bar" else PLAIN_PERIOD_S
        if fraction < 1.0 and now - self.last_s < period:
            return
        self.last_s = now
        self.finished = fraction >= 1.0
        text = self._text(fraction, now - self.start_s)
        if self.mode == "bar":
            filled = int(fraction * BAR_WIDTH)
            bar = "#" * filled + "." * (BAR_WIDTH - filled)
            self.stream.write(f"\r{self.label} [{bar}] {text}\x1b[K")
            self.open_line = not self.finished
            if self.finished:
                self.stream.write("\n")
        else:
            self.stream.write(f"{self.label}: {text}\n")
        self.stream.flush()

    def _text(self, fraction: float, elapsed_s: float) -> str:
        text = f"{fraction * 100:5.1f}% in {format_duration(elapsed_s)}"
        if 0.0 < fraction < 1.0 and elapsed_s >= 1.0:
            text += f", ETA {format_duration(elapsed_s * (1.0 - fraction) / fraction)}"
        return text

    def close(self) -> None:
        """End an unfinished bar's line, so what follows (an error, a stop) starts afresh."""
        if self.open_line:
            self.stream.write("\n")
            self.stream.flush()
            self.open_line = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
