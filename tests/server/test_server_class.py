"""The lecturer's view through the API: roles in the key file, each key's tries kept by
the server, lecturer-only class routes (403 for students), the challenge's ranking."""

from __future__ import annotations

import csv
import io

import httpx
import pytest

from server.roles import read_key_file
from tests.support.loopback import loopback
from tests.support.server_process import ServerProcess

KEYS = (
    "# a class: keys alone are students (as before roles), roles and names may follow\n"
    "key-ada\n"
    "key-bo student Bo Ek\n"
    "key-cy STUDENT Cy\n"
    "key-lee lecturer Dr Lee\n"
)
LECTURER_ROUTES = (
    ("GET", "/v1/class/tries"),
    ("GET", "/v1/class/tries.csv"),
    ("GET", "/v1/class/ranking"),
    ("PUT", "/v1/class/challenge"),
    ("DELETE", "/v1/class/challenge"),
)


def a_try(plant="hydraulic", e_max_mm=2.0, p_used_kw=1.0, whole=True, w4=75.0) -> dict:
    return {
        "settings": {"controller": "PID+FSA", "plant": plant, "trajectory": "paper", "w4": w4},
        "start_s": 0.0,
        "end_s": 38.0,
        "e_rms_mm": e_max_mm / 2,
        "e_max_mm": e_max_mm,
        "p_used_kw": p_used_kw,
        "n_shift": 120,
        "whole_loop": whole,
    }


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("class")
    keys = folder / "keys.txt"
    keys.write_text(KEYS)
    with ServerProcess(folder / "data", ["--workers", "1"], env={"DDC_API_KEYS": str(keys)}) as srv:
        yield srv


def client_for(server, key: str) -> httpx.Client:
    return httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=30)


def test_key_file_roles_and_names(tmp_path):
    path = tmp_path / "keys.txt"
    path.write_text(KEYS)
    entries = read_key_file(path)
    assert [(e.key, e.role, e.name) for e in entries] == [
        ("key-ada", "student", ""),
        ("key-bo", "student", "Bo Ek"),
        ("key-cy", "student", "Cy"),
        ("key-lee", "lecturer", "Dr Lee"),
    ]
    path.write_text("key-x teacher\n")
    with pytest.raises(ValueError, match=r"line 1: role must be one of .*'teacher'"):
        read_key_file(path)


@pytest.mark.slow  # the module's real server
def test_students_get_403_on_lecturer_routes(server):
    challenge = {"plant": "hydraulic", "e_max_mm": 3.0}
    with client_for(server, "key-ada") as ada, client_for(server, "key-lee") as lee:
        for method, path in LECTURER_ROUTES:
            body = challenge if method == "PUT" else None
            answer = ada.request(method, path, json=body)
            assert answer.status_code == 403, (method, path, answer.text)
            assert "lecturer" in answer.json()["detail"]
        assert loopback.get(server.url + "/v1/class/tries").status_code == 401
        for method, path in LECTURER_ROUTES:
            body = challenge if method == "PUT" else None
            assert lee.request(method, path, json=body).status_code in (200, 204), path


@pytest.mark.slow  # the module's real server
def test_a_students_tries_survive_a_reload_and_a_restart(server):
    with client_for(server, "key-cy") as cy:
        posted = [cy.post("/v1/tries", json=a_try(p_used_kw=p)).json() for p in (1.5, 1.2)]
    with client_for(server, "key-cy") as again:  # a new tab: the same key, a new client
        assert [t["id"] for t in again.get("/v1/tries").json()] == [t["id"] for t in posted]
    server.stop()
    server.start()
    with client_for(server, "key-cy") as after:
        kept = after.get("/v1/tries").json()
    assert [(t["id"], t["p_used_kw"]) for t in kept] == [(t["id"], t["p_used_kw"]) for t in posted]


@pytest.mark.slow  # the module's real server
def test_a_student_never_receives_another_students_settings(server):
    with client_for(server, "key-ada") as ada, client_for(server, "key-bo") as bo:
        secret = ada.post("/v1/tries", json=a_try(w4=123.25, e_max_mm=0.5, p_used_kw=0.01))
        assert secret.status_code == 201, secret.text
        ada.put("/v1/class/challenge", json={"e_max_mm": 3.0})  # refused: a student
        seen = [bo.get("/v1/tries").text, bo.get("/v1/challenge").text]
        seen += [bo.request(m, p).text for m, p in LECTURER_ROUTES if m == "GET"]
        # Under a challenge that Ada's try leads, Bo sees the best value, not whose or how.
        with client_for(server, "key-lee") as lee:
            lee.put("/v1/class/challenge", json={"e_max_mm": 3.0}).raise_for_status()
            try:
                status = bo.get("/v1/challenge")
                assert status.json()["best_p_used_kw"] == 0.01
                assert status.json()["your_rank"] is None
                seen.append(status.text)
            finally:
                lee.delete("/v1/class/challenge")
    for text in seen:
        assert "123.25" not in text and secret.json()["id"] not in text
        assert "owner" not in text and "student" not in text
    assert all("settings" not in text for text in seen[1:])  # status and 403s only


@pytest.mark.slow  # the module's real server
def test_bad_try_is_422_naming_the_field(server):
    with client_for(server, "key-bo") as bo:
        answer = bo.post("/v1/tries", json={**a_try(), "e_max_mm": -1})
        assert answer.status_code == 422
        assert answer.json()["detail"][0]["loc"][-1] == "e_max_mm"
        formula = a_try()
        formula["settings"]["trajectory"] = "=HYPERLINK(0)"
        answer = bo.post("/v1/tries", json=formula)
        assert answer.status_code == 422
        assert answer.json()["detail"][0]["loc"][-1] == "trajectory"
        answer = bo.put("/v1/tries", json=a_try())
        assert answer.status_code == 405


@pytest.mark.slow  # a server of its own
def test_the_challenge_ranks_exactly_the_students_tries_that_meet_it(tmp_path):
    keys = tmp_path / "keys.txt"
    keys.write_text(KEYS)
    with ServerProcess(
        tmp_path / "data", ["--workers", "1"], env={"DDC_API_KEYS": str(keys)}
    ) as srv:
        with (
            client_for(srv, "key-ada") as ada,
            client_for(srv, "key-bo") as bo,
            client_for(srv, "key-lee") as lee,
        ):
            assert ada.get("/v1/challenge").json()["challenge"] is None
            put = lee.put("/v1/class/challenge", json={"plant": "hydraulic", "e_max_mm": 3.0})
            assert put.status_code == 200, put.text
            assert lee.put("/v1/class/challenge", json={"e_max_mm": 0}).status_code == 422

            def post(client, **kw):
                return client.post("/v1/tries", json=a_try(**kw)).json()["id"]

            meet_a = post(ada, e_max_mm=2.5, p_used_kw=1.2)
            post(ada, e_max_mm=3.5, p_used_kw=0.5)  # error too large
            post(ada, plant="ideal", e_max_mm=1.0, p_used_kw=0.3)  # another plant
            post(bo, e_max_mm=1.0, p_used_kw=0.2, whole=False)  # not a whole loop
            meet_b = post(bo, e_max_mm=3.0, p_used_kw=0.9)  # at the limit: meets it
            meet_c = post(ada, e_max_mm=1.0, p_used_kw=1.4)
            demo = post(lee, e_max_mm=0.5, p_used_kw=0.1)  # the lecturer's: not the class's
            assert [t["id"] for t in lee.get("/v1/tries").json()] == [demo]

            ranking = lee.get("/v1/class/ranking").json()
            assert [t["id"] for t in ranking] == [meet_b, meet_a, meet_c]
            ada_owner = ranking[1]["owner"]  # no name in the key file: named by owner id
            assert ada_owner.startswith("key_")
            assert [t["student"] for t in ranking] == ["Bo Ek", ada_owner, ada_owner]
            mine = ada.get("/v1/challenge").json()
            assert (mine["your_rank"], mine["qualifying"]) == (2, 3)
            assert (mine["best_p_used_kw"], mine["your_best_p_used_kw"]) == (0.9, 1.2)

            table = lee.get("/v1/class/tries.csv")
            assert table.headers["content-type"].startswith("text/csv")
            rows = list(csv.DictReader(io.StringIO(table.text)))
            assert len(rows) == 6
            units = {"e_max_mm", "p_used_kw", "w1_per_j", "w4_n_per_j", "stored_at_unix_s"}
            assert units <= set(rows[0])
            assert {r["student"] for r in rows} == {"Bo Ek", ada_owner}

            assert lee.delete("/v1/class/challenge").status_code == 204
            assert lee.get("/v1/class/ranking").json() == []
