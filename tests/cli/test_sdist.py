"""The source distribution carries the tests, the lock, the docs and no build or cache files.

Built with setuptools' own PEP 517 hook (``python -m build --sdist`` calls the same), in a
copy of the tracked files, so the checkout gains no ``*.egg-info``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def tracked_files() -> list[str]:
    listing = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    )
    return [name for name in listing.stdout.decode().split("\0") if name]


@pytest.fixture(scope="module")
def sdist_names(tmp_path_factory) -> set[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout to know the tracked files")
    source = tmp_path_factory.mktemp("source")
    for name in tracked_files():
        if (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    dist = tmp_path_factory.mktemp("dist")
    build = f"from setuptools import build_meta; print(build_meta.build_sdist({str(dist)!r}))"
    made = subprocess.run(
        [sys.executable, "-c", build], cwd=source, capture_output=True, text=True, timeout=300
    )
    assert made.returncode == 0, made.stderr
    archive = dist / made.stdout.split()[-1]
    with tarfile.open(archive) as tar:
        top = archive.name.removesuffix(".tar.gz")
        return {name.removeprefix(top + "/") for name in tar.getnames()}


def test_the_sdist_carries_tests_lock_and_docs(sdist_names):
    for name in [
        "pyproject.toml",
        "constraints.txt",
        "README.md",
        "LICENSE",
        "MANIFEST.in",
        "tests/conftest.py",
        "tests/cli/test_sdist.py",
        "tests/support/server_process.py",
        "docs/api.md",
        "docs/labs/lab1-pid-fsa-w4.ipynb",
        "docs/report/report.md",
        "benchmarks/solver.py",
    ]:
        assert name in sdist_names, name
    tests = {n for n in sdist_names if n.startswith("tests/") and n.endswith(".py")}
    on_disk = {str(p.relative_to(ROOT)) for p in (ROOT / "tests").rglob("*.py")}
    assert on_disk <= tests, sorted(on_disk - tests)


def test_the_sdist_carries_no_build_or_cache_files(sdist_names):
    junk = [n for n in sdist_names if "__pycache__" in n or n.endswith((".pyc", ".nbi", ".nbc"))]
    assert junk == []
