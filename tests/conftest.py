"""Shared by every test: skips by marker where a real part is missing.

``browser`` tests need Debian's chromium, ``dask`` tests the ``distributed`` package;
where one is missing its tests are skipped with the reason, not failed. The fast edit
loop runs ``python3 -m pytest -m "not slow"``; CI runs everything.

The suite runs on every core (pytest-xdist, ``-n auto --dist loadgroup`` in pyproject,
without xdist's reordering by group size): every browser test shares one worker, so two
software-rendered chromiums never compete; a module with a module-scoped fixture (a
server, a cluster) keeps its tests on one worker, so the fixture starts once; every other
test goes to whichever worker is free. The browser group goes first, then the other slow
tests, and the fast ones fill in last, so that both workers finish together.

Before the workers start, the numba kernels that the cache lacks are compiled once (as
``ddc warmup`` does, with its progress line): otherwise, on a fresh clone, each worker and
each server a test starts would compile them again (CPU spent several times over; on a
quiet 2-core machine the wall time differs little, since the workers compiled side by side).
"""

from __future__ import annotations

import importlib.util
import shutil

import pytest

from tests.support.pytest_internals import fixture_definitions

_NEEDS = {
    "browser": (lambda: shutil.which("chromium") is not None, "chromium is not installed"),
    "dask": (
        lambda: importlib.util.find_spec("distributed") is not None,
        "dask distributed is not installed",
    ),
}


# Tests of these markers drive a real browser, cluster or MIQP solver: always slow.
_SLOW_BY_NATURE = ("browser", "dask", "scip")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the kernels numba's cache lacks, in the main process only."""
    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly:
        return
    from ddc_core.warmup import TASKS, warm

    terminal = config.pluginmanager.get_plugin("terminalreporter")
    if terminal is not None:
        warm(
            TASKS,
            _TerminalStream(terminal),
            notice="tests: compiling the numba kernels once, before the workers start...",
        )


class _TerminalStream:
    """The file-like end of pytest's terminal that :func:`ddc_core.warmup.warm` writes to."""

    def __init__(self, terminal) -> None:
        self.terminal = terminal

    def write(self, text: str) -> None:
        self.terminal.write(text, flush=True)

    def flush(self) -> None:
        pass


@pytest.hookimpl(tryfirst=True)  # before ``-m "not slow"`` deselects
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark browser, dask and scip tests slow, group and order them for the workers, and
    skip those whose real part is missing."""
    for item in items:
        if any(marker in item.keywords for marker in _SLOW_BY_NATURE):
            item.add_marker(pytest.mark.slow)
        group = _worker_group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
    # Within a tier, a module that shares a server goes first: it runs on one worker, and
    # coming last it would leave the other worker idle at the end.
    items.sort(
        key=lambda item: (
            "browser" not in item.keywords,
            "slow" not in item.keywords,
            item.get_closest_marker("xdist_group") is None,
        )
    )
    for marker, (available, reason) in _NEEDS.items():
        if available():
            continue
        skip = pytest.mark.skip(reason=reason)
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)


def _worker_group(item: pytest.Item) -> str | None:
    """The test's xdist group: ``"browser"``; the module's path if the module defines a
    wider-scoped fixture the test uses; else None (the test alone)."""
    if "browser" in item.keywords:
        return "browser"
    module = item.nodeid.split("::")[0]
    for scope, defined_in in fixture_definitions(item):
        if scope != "function" and defined_in == module:
            return module
    return None
