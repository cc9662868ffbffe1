"""Shared by every test: skips by marker where a real part is missing.

``browser`` tests need Debian's chromium, ``dask`` tests the ``distributed`` package;
where one is missing its tests are skipped with the reason, not failed. The fast edit
loop runs ``python3 -m pytest -m "not slow"``; CI runs everything.
"""

from __future__ import annotations

import importlib.util
import shutil

import pytest

_NEEDS = {
    "browser": (lambda: shutil.which("chromium") is not None, "chromium is not installed"),
    "dask": (lambda: importlib.util.find_spec("distributed") is not None,
             "dask distributed is not installed"),
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the tests of a marker whose real part this machine lacks."""
    for marker, (available, reason) in _NEEDS.items():
        if available():
            continue
        skip = pytest.mark.skip(reason=reason)
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)
