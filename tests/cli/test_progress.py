"""Progress on a terminal (a bar with ETA) and off one (a plain line every few seconds)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ddc_core import progress as progress_module
from ddc_core.progress import PLAIN_PERIOD_S, Progress, format_duration

ROOT = Path(__file__).resolve().parents[2]


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def clock(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(progress_module.time, "monotonic", clock)
    return clock


def test_plain_lines_at_most_every_period_then_the_end(clock):
    stream = io.StringIO()
    progress = Progress(stream, "auto", "reproduce")  # a StringIO is no terminal: plain
    progress(0.01)
    clock.now += PLAIN_PERIOD_S / 2
    progress(0.02)
    clock.now += PLAIN_PERIOD_S
    progress(0.5)
    progress(1.0)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in stream.getvalue(), lines
    assert lines[1] == "reproduce:  50.0% in 8 s, ETA 8 s", lines
    assert lines[2].startswith("reproduce: 100.0% in 8 s")


def test_bar_on_a_terminal_shows_eta_and_ends_its_line_on_close(clock):
    stream = Tty()
    with Progress(stream, "auto", "simulate") as progress:
        clock.now += 30
        progress(0.25)
    text = stream.getvalue()
    assert text.startswith("\rsimulate [#######.......................]  25.0% in 30 s")
    assert "ETA 1 min 30 s" in text and text.endswith("\n")


def test_none_is_silent_and_a_bad_mode_names_the_flag(clock):
    stream = Tty()
    Progress(stream, "none")(0.5)
    assert stream.getvalue() == ""
    with pytest.raises(ValueError, match="--progress"):
        Progress(stream, "fancy")


def test_durations_read_as_people_say_them():
    assert [format_duration(s) for s in (4.4, 65, 3725)] == ["4 s", "1 min 05 s", "1 h 02 min"]


@pytest.mark.slow
def test_progress_reaches_a_non_terminal_stderr_on_a_long_run(tmp_path):
    """Two plain progress lines, the second within 10 s of the first (a liveness bound)."""
    command = [sys.executable, "-m", "ddc_cli", "simulate", "--controller", "mpc1"]
    process = subprocess.Popen(
        [*command, "--solver", "de", "--duration", "30"],  # minutes of work
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    arrivals: list[tuple[float, str]] = []

    def read() -> None:
        for line in process.stderr:
            if line.startswith("simulate:"):
                arrivals.append((time.monotonic(), line))

    threading.Thread(target=read, daemon=True).start()
    try:
        deadline = time.monotonic() + 120  # start-up and imports on a loaded machine
        while len(arrivals) < 1 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.1)
        assert arrivals, "no progress line on stderr"
        first = arrivals[0][0]
        while len(arrivals) < 2 and time.monotonic() < first + 10 and process.poll() is None:
            time.sleep(0.1)
        assert len(arrivals) >= 2, arrivals
        assert arrivals[1][0] - first <= 10, arrivals
        assert "%" in arrivals[1][1] and "ETA" in arrivals[1][1], arrivals
    finally:
        process.kill()
        process.wait()


def test_a_lab_notebook_wait_prints_one_line_when_short(capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("labkit", ROOT / "docs" / "labs" / "labkit.py")
    labkit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(labkit)
    states = iter([{"finished": k, "total": 3} for k in range(4)])
    labkit._poll(
        lambda: next(states),
        lambda s: s["finished"] == s["total"],
        lambda s: f"sweep: {s['finished']}/{s['total']} finished",
        timeout_s=60,
        interval_s=0.01,
    )
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sweep: 3/3 finished"), lines
