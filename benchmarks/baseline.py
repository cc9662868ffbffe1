"""Another commit's server, to measure side by side with this tree's in one run.

:func:`baseline_server_class` exports ``ref`` (``git archive``) into a temporary folder
compiles its kernels there (``ddc warmup``, minutes: numba's cache is per source path)
and loads that tree's own ``tests.support.server_process.ServerProcess``, whose
``start()`` runs the server from the tree it lives in.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["baseline_server_class"]

ROOT = Path(__file__).resolve().parent.parent


def baseline_server_class(ref: str) -> tuple[type, str, tempfile.TemporaryDirectory]:
    """(``ServerProcess`` of ``ref``, its commit, the folder to clean up when done)."""
    commit = subprocess.run(
        ["git", "rev-parse", "--short", ref], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    folder = tempfile.TemporaryDirectory(prefix=f"ddc-baseline-{commit}-")
    archive = subprocess.run(
        ["git", "archive", "--format=tar", commit], cwd=ROOT, capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", folder.name], input=archive, check=True)
    env = {**os.environ, "PYTHONPATH": folder.name}
    subprocess.run(
        [sys.executable, "-m", "ddc_cli", "warmup"],
        cwd=folder.name,
        env=env,
        check=True,
        capture_output=True,
        timeout=1800,
    )
    path = Path(folder.name) / "tests" / "support" / "server_process.py"
    spec = importlib.util.spec_from_file_location(f"baseline_{commit}_server_process", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ServerProcess, commit, folder
