"""Property-based checks of every operation against the live OpenAPI document.

Bounded: a few examples per operation, no deadline, one small server. Every answer must
conform to the document (status codes, content types, bodies) and none may be a 5xx.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import negative_data_rejection, positive_data_acceptance

from tests.support.server_process import ServerProcess

pytestmark = pytest.mark.slow  # every API operation fuzzed against a real server

# Short runs only: generated configs are queued for real, so cap what each may simulate.
ENV = {"DDC_MAX_DURATION_S": "1", "DDC_MAX_SWEEP_POINTS": "20"}


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory):
    with ServerProcess(
        tmp_path_factory.mktemp("schema") / "data", ["--workers", "1"], env=ENV
    ) as srv:
        yield schemathesis.openapi.from_url(srv.url + "/openapi.json")


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_every_operation_conforms_and_never_5xx(case):
    # Two checks are left out, on purpose. negative_data_rejection: the core models
    # validate in pydantic's lax mode, which takes false for an integer (as 0).
    # positive_data_acceptance: JSON Schema cannot state the cross-field rules (the
    # output period must be a multiple of the plant step, grid xor points) nor this
    # server's limits, so some schema-valid bodies are rightly answered 422.
    case.call_and_validate(
        timeout=20, excluded_checks=[negative_data_rejection, positive_data_acceptance]
    )
