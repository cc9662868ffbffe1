"""``/v1/studies`` on a real uvicorn server: one request, runs expanded here, same numbers."""

from __future__ import annotations

import time

import httpx
import pytest

from ddc_core.study import StudySpec, run_study
from ddc_core.study.cli import study_executor
from tests.study.conftest import TINY, numbers
from tests.support.server_process import ServerProcess

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    env = {"DDC_MAX_SWEEP_POINTS": "30"}
    with ServerProcess(tmp_path_factory.mktemp("st") / "data", ["--workers", "2"], env=env) as srv:
        yield srv


@pytest.fixture
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as c:
        yield c


def _wait(client, study_id, timeout_s=180.0):
    end = time.monotonic() + timeout_s
    while True:
        study = client.get(f"/v1/studies/{study_id}").raise_for_status().json()
        if study["finished"] == study["total"]:
            return study
        assert time.monotonic() < end, study
        time.sleep(0.1)


def test_a_study_runs_server_side_with_the_numbers_of_the_local_pool(client, tmp_path):
    answer = client.post("/v1/studies", json=TINY)
    assert answer.status_code == 202, answer.text
    body = answer.json()
    assert body["total"] == 12 and body["controllers"] == ["PID+FSA", "MPC1", "MPC2"]
    done = _wait(client, body["id"])
    assert done["counts"]["succeeded"] == 12 and done["progress"] == 1.0
    assert done["paired"]["MPC2"]["draws"] == 4
    spec = StudySpec.model_validate(TINY)
    with study_executor("local", 2) as pool:
        run_study(spec, tmp_path, pool)
    from ddc_core.study import StudyStore

    store = StudyStore(tmp_path, spec)
    local = numbers(store.rows())
    store.close()
    for run in done["runs"]:
        mine = local[(run["draw"], run["controller"])]
        for key in ("p_used_kw", "e_mse_mm2", "e_max_mm", "n_shift", "unproven_steps"):
            assert run[key] == mine[key], (run, key)
    # A study is stored once: its runs keep only their overrides.
    sweep = client.get(f"/v1/sweeps/{body['id']}").json()
    assert "truth.mass_kg" in sweep["points"][0]["overrides"]


def test_a_study_is_cancelled_in_one_request(client):
    long = TINY | {"draws": 8, "base": TINY["base"] | {"duration_s": 30.0}}
    body = client.post("/v1/studies", json=long).raise_for_status().json()
    cancelled = client.delete(f"/v1/studies/{body['id']}").raise_for_status().json()
    assert cancelled["total"] == 24
    final = _wait(client, body["id"], timeout_s=120)
    assert final["counts"]["cancelled"] >= 20
    assert final["counts"]["succeeded"] + final["counts"]["cancelled"] == 24


@pytest.mark.parametrize(
    ("body", "where"),
    [
        (TINY | {"draws": 11}, "draws"),  # 33 runs, more than the server's 30
        (TINY | {"base": {"duration_s": 900.0}}, "duration_s"),
        (TINY | {"baseline": "LQR"}, "baseline"),
    ],
)
def test_a_study_over_the_limits_is_refused_naming_the_field(client, body, where):
    answer = client.post("/v1/studies", json=body)
    assert answer.status_code == 422, answer.text
    assert where in answer.text


def test_another_key_or_a_sweep_is_not_a_study(client):
    assert client.get("/v1/studies/swp_nothing").status_code == 404
    sweep = client.post(
        "/v1/sweeps", json={"base": {"duration_s": 0.2}, "grid": {"controller.w4": [0.0]}}
    ).json()
    assert client.get(f"/v1/studies/{sweep['id']}").status_code == 404
