"""Keys: keyed owner ids, a loud warning for a readable key file, per-key metrics, the
bearer scheme in the OpenAPI document, and no framing of the API or /docs."""

from __future__ import annotations

import hashlib
import logging
import os

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.auth import SECRET_NAME
from server.settings import Settings
from server.store import Store
from tests.support.fake_executor import ControlledExecutor

KEYS = {"alice": "key-alice-auth", "bob": "key-bob-auth"}


def _app(tmp_path, mode: int = 0o600):
    keys = tmp_path / "keys.txt"
    keys.write_text("\n".join(KEYS.values()) + "\n")
    os.chmod(keys, mode)
    settings = Settings(data_dir=tmp_path / "data", api_keys=keys)
    return create_app(settings, executor=ControlledExecutor(slots=1))


def _as(who: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {KEYS[who]}"}


def _unsalted(key: str) -> str:
    return "key_" + hashlib.sha256(key.encode()).hexdigest()[:16]


def test_owner_ids_are_keyed_hashes_and_old_ids_are_moved_to_them(tmp_path):
    data = tmp_path / "data"
    Store(data / "ddc.sqlite3").create_run(_unsalted(KEYS["alice"]), "{}")  # an older store
    with TestClient(_app(tmp_path)) as client:
        owners = client.app.state.keys
        runs = client.get("/v1/runs", headers=_as("alice")).json()
    assert runs["count"] == 1  # the old run is alice's still
    assert (data / SECRET_NAME).stat().st_mode & 0o777 == 0o600
    for key, owner in owners.items():
        assert owner.startswith("key_") and owner != _unsalted(key)
    with TestClient(_app(tmp_path)) as client:
        assert client.app.state.keys == owners  # the secret is kept


def test_a_key_file_others_can_read_is_warned_about(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="ddc.server"):
        _app(tmp_path, 0o644)
    assert any("can be read by other users" in r.message for r in caplog.records)
    caplog.clear()
    private = tmp_path / "private"
    private.mkdir()
    with caplog.at_level(logging.WARNING, logger="ddc.server"):
        _app(private, 0o600)
    assert not any("can be read by other users" in r.message for r in caplog.records)


def test_metrics_show_only_the_callers_own_queue(tmp_path):
    with TestClient(_app(tmp_path)) as client:
        for who in ("alice", "bob", "bob"):
            client.post("/v1/runs", headers=_as(who), json={"duration_s": 1})
        owners = client.app.state.keys
        text = client.get("/metrics", headers=_as("alice")).text
    depth = [line for line in text.splitlines() if line.startswith("ddc_queue_depth{")]
    assert depth == [f'ddc_queue_depth{{owner="{owners[KEYS["alice"]]}"}} 0.0'], depth
    assert owners[KEYS["bob"]] not in text
    assert 'ddc_runs{status="queued"} 2.0' in text  # the aggregate over every key


@pytest.mark.parametrize("path", ["/v1/health", "/docs", "/openapi.json", "/v1/runs"])
def test_no_answer_may_be_framed(tmp_path, path):
    with TestClient(_app(tmp_path)) as client:
        answer = client.get(path)
    assert answer.headers["x-frame-options"] == "DENY"
    assert answer.headers["content-security-policy"] == "frame-ancestors 'none'"


def test_the_openapi_document_declares_the_bearer_scheme(tmp_path):
    with TestClient(_app(tmp_path)) as client:
        document = client.get("/openapi.json").json()
        assert client.get("/v1/runs").status_code == 401
        assert client.get("/v1/runs", headers=_as("bob")).status_code == 200
    schemes = document["components"]["securitySchemes"]
    assert schemes == {
        "HTTPBearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "An API key from the DDC_API_KEYS file.",
        }
    }
    assert document["paths"]["/v1/runs"]["post"]["security"] == [{"HTTPBearer": []}]
