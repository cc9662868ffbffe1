"""Property-based checks of every operation against the live OpenAPI document.

Bounded: a few examples per operation, no deadline, one small server. Every answer must
conform to the document (status codes, content types, bodies) and none may be a 5xx;
bodies with lone surrogates in values and keys get a 4xx.
"""

from __future__ import annotations

import json

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import negative_data_rejection, positive_data_acceptance

from tests.support.loopback import loopback
from tests.support.server_process import ServerProcess

pytestmark = pytest.mark.slow  # every API operation fuzzed against a real server

# Short runs only: generated configs are queued for real, so cap what each may simulate.
ENV = {"DDC_MAX_DURATION_S": "1", "DDC_MAX_SWEEP_POINTS": "20"}


KEY = "key-schema-fuzz"
AUTH = {"Authorization": f"Bearer {KEY}"}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("schema")
    keys = folder / "keys.txt"
    keys.write_text(KEY + "\n")
    keys.chmod(0o600)
    env = {**ENV, "DDC_API_KEYS": str(keys)}
    with ServerProcess(folder / "data", ["--workers", "1"], env=env) as srv:
        yield srv


@pytest.fixture(scope="module")
def api_schema(server):
    return schemathesis.openapi.from_url(server.url + "/openapi.json")


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_every_operation_conforms_and_never_5xx(case):
    # Two checks are left out, on purpose. negative_data_rejection: the core models
    # validate in pydantic's lax mode, which takes false for an integer (as 0).
    # positive_data_acceptance: JSON Schema cannot state the cross-field rules (the
    # output period must be a multiple of the plant step, grid xor points) nor this
    # server's limits, so some schema-valid bodies are rightly answered 422.
    # With a key, like a real client: the document declares the bearer scheme, and the
    # checks also send each case without it (401 expected).
    case.call_and_validate(
        headers=AUTH,
        timeout=20,
        excluded_checks=[negative_data_rejection, positive_data_acceptance],
    )


# Text with lone UTF-16 surrogates, which JSON's \\u escapes can carry and UTF-8 cannot.
_SURROGATES = st.text(st.characters(min_codepoint=0xD800, max_codepoint=0xDFFF), min_size=1)
_TEXT = st.one_of(_SURROGATES, st.text(max_size=3).map(lambda t: t + "\ud800"))
_BODIES = st.one_of(
    st.builds(lambda v: {"plant": {"kind": v}}, _TEXT),
    st.builds(lambda k: {"plant": {k: 1}}, _TEXT),
    st.builds(lambda k: {k: {"kind": "ideal"}}, _TEXT),
    st.builds(lambda k: {"grid": {k: [1.0]}}, _TEXT),
    st.builds(lambda v: {"grid": {"controller.w4": [v]}}, _TEXT),
    st.builds(lambda v: {"points": [{"controller.w4": v}]}, _TEXT),
    st.builds(lambda v: {"base": {"controller": {"kind": v}}, "points": [{}]}, _TEXT),
)


@given(body=_BODIES, path=st.sampled_from(["/v1/runs", "/v1/sweeps"]))
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
def test_lone_surrogates_anywhere_in_a_body_are_4xx(server, body, path):
    content = json.dumps(body)  # ASCII, the surrogates as \\u escapes
    answer = loopback.post(
        server.url + path,
        content=content,
        headers={"Content-Type": "application/json", **AUTH},
        timeout=20,
    )
    assert 400 <= answer.status_code < 500, (content, answer.status_code, answer.text)
    answer.json()  # valid JSON, valid UTF-8
