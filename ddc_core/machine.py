"""The machine a command runs on, in one line for reports: cores, CPU model, system."""

from __future__ import annotations

import os
import platform
from pathlib import Path

__all__ = ["cpu_model", "describe_machine"]


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The CPU's model name (Linux's ``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Hardware", "cpu model") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def describe_machine() -> str:
    """``2 cores, AMD EPYC (Linux x86_64, Python 3.11.7)``."""
    cores = os.cpu_count() or 1
    return (
        f"{cores} core{'s' if cores != 1 else ''}, {cpu_model()} "
        f"({platform.system()} {platform.machine()}, Python {platform.python_version()})"
    )
