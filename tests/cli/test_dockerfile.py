"""The Dockerfile, read (no engine runs here): one port setting, a portable numba cache."""

from __future__ import annotations

import re
from pathlib import Path

DOCKERFILE = Path(__file__).resolve().parents[2] / "Dockerfile"


def instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) pairs, continuation lines joined, comments left out."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    pairs = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            pairs.append((word.upper(), rest.strip()))
    return pairs


def only(name: str) -> str:
    found = [rest for word, rest in instructions() if word == name]
    assert len(found) == 1, (name, found)
    return found[0]


def env() -> dict[str, str]:
    pairs = re.findall(r"(\w+)=(\S+)", " ".join(r for w, r in instructions() if w == "ENV"))
    return dict(pairs)


def test_one_port_setting_feeds_the_server_expose_and_healthcheck():
    assert only("ARG") == "DDC_PORT=8000"
    assert env()["DDC_PORT"] == "${DDC_PORT}"
    assert "8000" not in only("HEALTHCHECK") and "os.environ['DDC_PORT']" in only("HEALTHCHECK")
    assert '--port \\"$DDC_PORT\\"' in only("CMD") and "exec ddc serve" in only("CMD")
    assert only("EXPOSE").split()[0] == "${DDC_PORT}"


def test_the_numba_cache_targets_a_generic_cpu_at_build_and_run():
    assert env()["NUMBA_CPU_NAME"] == "generic"
    words = [w for w, _ in instructions()]
    assert words.index("ENV") < words.index("RUN")  # set before `ddc warmup` compiles


def test_the_base_image_is_pinned_by_digest():
    assert re.fullmatch(r"python:3\.11-slim@sha256:[0-9a-f]{64}", only("FROM"))
