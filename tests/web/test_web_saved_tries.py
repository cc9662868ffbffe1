"""A student's dashboard tries are kept by the job API: a new tab with the same key gets
them back; another student's tab does not (real ``ddc serve`` with keys, its dashboard
sidecar, headless websocket clients)."""

from __future__ import annotations

import time

import pytest

from tests.support.dashboard_probe import ProbeClient, wait_until
from tests.support.loopback import loopback
from tests.support.server_process import keyed_with_dashboard

pytestmark = pytest.mark.slow  # a real job API with keys and its dashboard

KEY_A, KEY_B = "key-ada-0123456789", "key-bo-9876543210"
TABLE_HEAD = "| # | settings | span s |"


def _tries(server, key):
    answer = loopback.get(f"{server.url}/v1/tries", headers={"Authorization": f"Bearer {key}"})
    return answer.raise_for_status().json()


def _tab(port, key):
    probe = ProbeClient(f"ws://127.0.0.1:{port}")
    probe.wait_for_gui("Submit run", timeout_s=60)
    probe.wait_for_markdown("enter your API key", timeout_s=30)
    probe.set_value("API key", key)
    probe.set_value("Use key", True)
    probe.wait_for_markdown(f"key accepted (ending `{key[-4:]}`)")
    return probe


@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    root = tmp_path_factory.mktemp("saved")
    keys = f"{KEY_A} student Ada\n{KEY_B} student Bo\nkey-lee lecturer Lee\n"
    server, port = keyed_with_dashboard(root, keys)
    server.start(timeout_s=300)
    try:
        yield server, port
    finally:
        server.stop()


def _finish_a_try(probe, server, key) -> list[dict]:
    """Change W4 now and then until the API holds a try of ``key`` (a change of settings
    ends the try under way, kept from 2 s of simulated time); the key's tries."""
    deadline, w4 = time.monotonic() + 120, 1.0
    while not (kept := _tries(server, key)):
        assert time.monotonic() < deadline, "no try reached the job API"
        time.sleep(3.0)
        probe.set_value("W4 slider", w4)
        w4 = 2.0 if w4 == 1.0 else 1.0
    return kept


def _rows(table: str) -> list[str]:
    """The data rows of a Markdown table (its header row left out)."""
    return [line for line in table.splitlines() if line.startswith("| ")][1:]


def test_a_try_survives_a_new_tab_and_stays_with_its_key(serve):
    server, port = serve
    first = _tab(port, KEY_A)
    try:
        kept = _finish_a_try(first, server, KEY_A)
        assert kept[0]["settings"]["controller"] == "PID+FSA"
        assert kept[0]["end_s"] - kept[0]["start_s"] >= 2.0
    finally:
        first.close()
    again = _tab(port, KEY_A)  # a reload: a new session with the same key
    other = _tab(port, KEY_B)
    try:
        table = again.wait_for_markdown(TABLE_HEAD, timeout_s=30)
        assert f"| {kept[0]['e_rms_mm']:.2f} |" in table
        mine = _finish_a_try(other, server, KEY_B)
        # Bo's own: none of Ada's (two of Bo's when the last change ended another).
        assert mine and not {t["id"] for t in mine} & {t["id"] for t in _tries(server, KEY_A)}
        # Bo's table holds Bo's tries only (one, or two if a second ended meanwhile).
        other.wait_for_markdown(TABLE_HEAD, timeout_s=30)
        wait_until(
            lambda: len(_rows(other.markdown_containing(TABLE_HEAD))) == len(_tries(server, KEY_B)),
            what="Bo's table and Bo's kept tries alike",
        )
        _lecturer_sees_the_class(port, again, server)
    finally:
        again.close()
        other.close()


def _lecturer_sees_the_class(port, student, server):
    """The lecturer's Class tab: every try by name, none in projector mode, a challenge
    that the student's Class tab then ranks. The students' tabs still run, so a try can
    end meanwhile: each check counts the tries the API holds at that moment."""

    def class_size() -> int:
        return len(_tries(server, KEY_A)) + len(_tries(server, KEY_B))

    def rows_are_the_class(head: str) -> bool:
        return len(_rows(lee.markdown_containing(head) or "")) == class_size()

    lee = _tab(port, "key-lee")
    try:
        wait_until(lambda: rows_are_the_class("| student | controller |"), what="every try")
        table = lee.markdown_containing("| student | controller |")
        assert "| Ada |" in table and "| Bo |" in table
        lee.set_value("Projector mode (hide names)", True)
        wait_until(lambda: rows_are_the_class("| # | controller |"), what="every try, unnamed")
        shown = lee.markdown_containing("| # | controller |")
        assert "Ada" not in shown and "Bo" not in shown
        lee.set_value("Challenge plant", "ideal")
        lee.set_value("Challenge e_max (mm)", 1000.0)
        lee.set_value("Challenge: whole loops only", False)
        lee.wait_for_gui("Challenge")
        wait_until(lambda: lee.set_value("Challenge", "Set") and _challenge(server)["challenge"])
        wait_until(
            lambda: (
                f"{class_size()} tries meet it"
                in (lee.markdown_containing("**Challenge:** ideal plant") or "")
            ),
            what="every try meeting the challenge",
        )
        wait_until(
            lambda: (
                f"{class_size()} tries meet it"
                in (student.markdown_containing("tries meet it") or "")
            ),
            timeout_s=30,
            what="the student's Class tab counting every try",
        )
        ranked = student.markdown_containing("tries meet it")
        assert "your rank: " in ranked and "none of your tries" not in ranked
    finally:
        lee.close()


def _challenge(server):
    answer = loopback.get(
        f"{server.url}/v1/challenge", headers={"Authorization": f"Bearer {KEY_A}"}
    )
    return answer.raise_for_status().json()
