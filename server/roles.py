"""Who is who in the key file: each key is a student unless marked ``lecturer``.

A line of the key file is ``KEY [ROLE] [NAME ...]``: the key, then optionally its role
(``student`` or ``lecturer``) and a display name (the rest of the line). A line with the
key alone, as in key files before roles, is a student named by its owner id. The
lecturer routes (``/v1/class/...``) answer 403 to every other key, and to every request
when no key file is set (then nobody is a lecturer).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from fastapi import Depends, HTTPException, Request

from .auth import owner_of

__all__ = ["KeyEntry", "Member", "read_key_file", "roster_of", "LecturerDep", "ROLES"]

Role = Literal["student", "lecturer"]
ROLES: tuple[Role, ...] = ("student", "lecturer")
# A display name longer than this is cut (it is shown on charts and in CSV files).
MAX_NAME_CHARS = 60


@dataclass(frozen=True)
class KeyEntry:
    """One line of the key file."""

    key: str
    role: Role = "student"
    name: str = ""


@dataclass(frozen=True)
class Member:
    """What the server knows of one owner: role and display name."""

    role: Role
    name: str


def read_key_file(path: Path) -> list[KeyEntry]:
    """The entries of ``path``; ValueError naming the line for an unknown role."""
    entries = []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        fields = line.split(maxsplit=2)
        if not fields or fields[0].startswith("#"):
            continue
        role = fields[1].lower() if len(fields) > 1 else "student"
        if role not in ROLES:
            raise ValueError(
                f"DDC_API_KEYS: {path} line {number}: role must be one of "
                f"{list(ROLES)}, got {fields[1]!r}"
            )
        name = fields[2].strip()[:MAX_NAME_CHARS] if len(fields) > 2 else ""
        entries.append(KeyEntry(fields[0], role, name))
    return entries


def roster_of(path: Path | None, keys: dict[str, str] | None) -> dict[str, Member]:
    """Owner id -> :class:`Member` for the key file ``path`` (empty without one)."""
    if path is None or keys is None:
        return {}
    return {keys[e.key]: Member(e.role, e.name or keys[e.key]) for e in read_key_file(path)}


async def _lecturer(request: Request, owner: Annotated[str, Depends(owner_of)]) -> str:
    member = request.app.state.roster.get(owner)
    if member is None or member.role != "lecturer":
        raise HTTPException(403, "this route is for lecturer keys only")
    return owner


LecturerDep = Annotated[str, Depends(_lecturer)]
