"""Shared by every test: skips by marker where a real part is missing.

``browser`` tests need Debian's chromium, ``dask`` tests the ``distributed`` package;
where one is missing its tests are skipped with the reason, not failed. The fast edit
loop runs ``python3 -m pytest -m "not slow"``; CI runs everything.

The suite runs on every core (pytest-xdist, ``-n auto --dist loadgroup`` in pyproject):
a module's tests stay on one worker, so its module-scoped servers start once, and every
browser test shares one worker, so two software-rendered chromiums never compete.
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


# Tests of these markers drive a real browser, cluster or MIQP solver: always slow.
_SLOW_BY_NATURE = ("browser", "dask", "scip")


@pytest.hookimpl(tryfirst=True)  # before ``-m "not slow"`` deselects
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark browser, dask and scip tests slow, group them for the workers, and skip those
    whose real part is missing."""
    for item in items:
        if any(marker in item.keywords for marker in _SLOW_BY_NATURE):
            item.add_marker(pytest.mark.slow)
        group = "browser" if "browser" in item.keywords else item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group(group))
    for marker, (available, reason) in _NEEDS.items():
        if available():
            continue
        skip = pytest.mark.skip(reason=reason)
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)
