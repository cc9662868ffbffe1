"""The pytest internals behind the suite's xdist grouping still say what it reads."""

import pytest

from tests.conftest import _worker_group
from tests.support.pytest_internals import fixture_definitions


@pytest.fixture(scope="module")
def shared_resource():
    return object()


def test_a_module_scoped_fixture_is_read_with_its_scope_and_module(request, shared_resource):
    module = request.node.nodeid.split("::")[0]
    found = fixture_definitions(request.node)
    assert found == [("module", module)]
    assert _worker_group(request.node) == module


def test_a_test_whose_wider_fixtures_live_elsewhere_gets_no_group(request, tmp_path):
    found = fixture_definitions(request.node)
    assert ("function", "") in found  # tmp_path, one of pytest's own
    assert ("session", "") in found  # tmp_path_factory, which tmp_path uses
    assert _worker_group(request.node) is None


def test_a_changed_pytest_fails_loudly(request, monkeypatch):
    monkeypatch.delattr(request.node, "_fixtureinfo")
    with pytest.raises(RuntimeError, match="no longer has item._fixtureinfo"):
        fixture_definitions(request.node)
