"""Fixtures of the dashboard tests."""

from __future__ import annotations

import pytest

from web.app import Dashboard


@pytest.fixture
def dashboard():
    """A factory of real dashboards on free loopback ports, all stopped after the test."""
    made = []

    def make(**kwargs):
        d = Dashboard("127.0.0.1", 0, **kwargs)
        made.append(d)
        return d

    yield make
    for d in made:
        d.stop()
