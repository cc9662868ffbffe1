"""Tries and the challenge in the server's SQLite file, beside the runs.

Each key keeps its last :data:`MAX_TRIES_PER_OWNER` tries (the oldest go first), so one
key cannot fill the disk. There is at most one challenge, set by a lecturer. Every
dashboard session reads the class's standing every few seconds, so the tries are parsed
once and kept in memory until the next write (this process is the only writer).
"""

from __future__ import annotations

import json
import threading
import time
import uuid

from .class_models import Challenge, TryIn, TryPublic
from .store import Store

__all__ = ["ClassStore", "MAX_TRIES_PER_OWNER"]

MAX_TRIES_PER_OWNER = 500

_SCHEMA = """
CREATE TABLE IF NOT EXISTS tries (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    owner TEXT NOT NULL,
    created_at REAL NOT NULL,
    try_json TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS tries_owner ON tries (owner, seq);
CREATE TABLE IF NOT EXISTS challenge (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    challenge_json TEXT NOT NULL
);
"""


class ClassStore:
    """The tries and the challenge, in ``store``'s database file."""

    def __init__(self, store: Store):
        self.store = store
        self._cache: list[tuple[str, TryPublic]] | None = None
        self._cache_lock = threading.Lock()
        with store._write_lock:
            store._conn().executescript(_SCHEMA)

    def add_try(self, owner: str, entry: TryIn) -> TryPublic:
        """Store ``entry`` for ``owner``; drop that owner's tries beyond the cap."""
        stored = TryPublic(id="try_" + uuid.uuid4().hex, created_at=time.time(), **dict(entry))
        body = entry.model_dump_json()
        with self._cache_lock, self.store._transaction() as conn:
            self._cache = None
            conn.execute(
                "INSERT INTO tries (id, owner, created_at, try_json) VALUES (?, ?, ?, ?)",
                (stored.id, owner, stored.created_at, body),
            )
            conn.execute(
                "DELETE FROM tries WHERE owner = ? AND seq NOT IN "
                "(SELECT seq FROM tries WHERE owner = ? ORDER BY seq DESC LIMIT ?)",
                (owner, owner, MAX_TRIES_PER_OWNER),
            )
        return stored

    def tries(self, owner: str | None = None) -> list[tuple[str, TryPublic]]:
        """(owner, try) of ``owner`` (None: everyone), oldest first."""
        with self._cache_lock:
            if self._cache is None:
                self._cache = self._read()
            every = self._cache
        return every if owner is None else [pair for pair in every if pair[0] == owner]

    def _read(self) -> list[tuple[str, TryPublic]]:
        sql = "SELECT id, owner, created_at, try_json FROM tries ORDER BY seq"
        rows = self.store._conn().execute(sql).fetchall()
        return [
            (
                row["owner"],
                TryPublic(
                    id=row["id"], created_at=row["created_at"], **json.loads(row["try_json"])
                ),
            )
            for row in rows
        ]

    def challenge(self) -> Challenge | None:
        """The challenge set, or None."""
        row = self.store._conn().execute("SELECT challenge_json FROM challenge").fetchone()
        return None if row is None else Challenge.model_validate_json(row[0])

    def set_challenge(self, challenge: Challenge | None) -> None:
        """Set (or with None, clear) the challenge."""
        with self.store._transaction() as conn:
            conn.execute("DELETE FROM challenge")
            if challenge is not None:
                conn.execute(
                    "INSERT INTO challenge (id, challenge_json) VALUES (1, ?)",
                    (challenge.model_dump_json(),),
                )
