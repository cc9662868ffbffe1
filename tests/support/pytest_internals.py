"""The one place where the suite reads pytest's internals.

pytest has no public API for the fixture definitions that a test's closure resolves to;
the xdist grouping in ``tests/conftest.py`` needs their scopes and the node ids they were
defined under. A collected test function keeps them in ``item._fixtureinfo``
(``name2fixturedefs``: fixture name -> its ``FixtureDef`` objects, each with ``scope`` and
``baseid``). If a pytest release renames any of these, :func:`fixture_definitions` raises
with the pytest version instead of letting the grouping go silently wrong, and
``tests/test_pytest_internals.py`` fails.
"""

from __future__ import annotations

import pytest

__all__ = ["fixture_definitions"]


def fixture_definitions(item: pytest.Item) -> list[tuple[str, str]]:
    """(scope, defining node id) of every fixture definition in a test's closure.

    Items that are not test functions (no fixture closure) have none.
    """
    if not isinstance(item, pytest.Function):
        return []
    try:
        by_name = item._fixtureinfo.name2fixturedefs
        return [(d.scope, d.baseid) for defs in by_name.values() for d in defs]
    except AttributeError as error:
        raise RuntimeError(
            f"pytest {pytest.__version__} no longer has item._fixtureinfo.name2fixturedefs "
            "with FixtureDef.scope and .baseid: update tests/support/pytest_internals.py"
        ) from error
