"""A study's results as they finish: one SQLite file in the study's output folder.

Every finished run is one committed row (draw, controller, metrics), so a study stopped
or killed loses at most the runs in flight, and a rerun skips every row already there.
The file holds the study it belongs to; another study in the same folder is refused.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from pathlib import Path

from .spec import StudySpec

__all__ = ["StudyStore", "STORE_NAME"]

STORE_NAME = "study.sqlite"
_SCHEMA = """
CREATE TABLE IF NOT EXISTS study (id INTEGER PRIMARY KEY CHECK (id = 1), spec TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    draw INTEGER NOT NULL,
    controller TEXT NOT NULL,
    session INTEGER NOT NULL,
    result TEXT NOT NULL,
    PRIMARY KEY (draw, controller)
);
CREATE TABLE IF NOT EXISTS sessions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_unix REAL NOT NULL,
    ended_unix REAL,
    ran INTEGER,
    executor TEXT,
    load_average TEXT
);
"""


class StudyStore:
    """The results of one study in ``folder/study.sqlite``.

    Parameters
    ----------
    folder : Path
        The study's output folder (made if missing).
    spec : StudySpec
        The study; must be the one the file was made for.

    Raises
    ------
    ValueError
        When the folder holds a different study.
    """

    def __init__(self, folder: Path, spec: StudySpec):
        folder.mkdir(parents=True, exist_ok=True)
        self.path = folder / STORE_NAME
        self.db = sqlite3.connect(self.path)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(_SCHEMA)
        text = spec.model_dump_json()
        row = self.db.execute("SELECT spec FROM study").fetchone()
        if row is None:
            self.db.execute("INSERT INTO study (id, spec) VALUES (1, ?)", (text,))
        elif StudySpec.model_validate_json(row[0]) != spec:
            self.db.close()
            raise ValueError(
                f"{self.path}: holds another study; give a new --out folder or delete it"
            )
        self.session = self.db.execute(
            "INSERT INTO sessions (started_unix) VALUES (?)", (time.time(),)
        ).lastrowid
        self.db.commit()

    def end_session(self, ran: int, executor: str) -> None:
        """Note how this session ended: runs done, executor, the 1/5/15 min load average."""
        self.db.execute(
            "UPDATE sessions SET ended_unix = ?, ran = ?, executor = ?, load_average = ? "
            "WHERE id = ?",
            (time.time(), ran, executor, json.dumps(os.getloadavg()), self.session),
        )
        self.db.commit()

    def sessions(self) -> list[dict]:
        """Every session that stored runs: start, end, runs, executor, load average."""
        cursor = self.db.execute(
            "SELECT started_unix, ended_unix, ran, executor, load_average FROM sessions "
            "WHERE ran > 0 ORDER BY id"
        )
        keys = ("started_unix", "ended_unix", "ran", "executor", "load_average")
        return [dict(zip(keys, row, strict=True)) for row in cursor]

    def done(self) -> set[tuple[int, str]]:
        """The (draw, controller) pairs already stored."""
        return {(d, c) for d, c in self.db.execute("SELECT draw, controller FROM runs")}

    def add(self, draw: int, controller: str, result: dict) -> None:
        """Store one finished run (committed at once)."""
        self.db.execute(
            "INSERT INTO runs (draw, controller, session, result) VALUES (?, ?, ?, ?)",
            (draw, controller, self.session, json.dumps(result)),
        )
        self.db.commit()

    def rows(self) -> list[tuple[int, str, int, dict]]:
        """Every stored run as (draw, controller, session, result), by draw."""
        cursor = self.db.execute(
            "SELECT draw, controller, session, result FROM runs ORDER BY draw, controller"
        )
        return [(d, c, s, json.loads(r)) for d, c, s, r in cursor]

    def close(self) -> None:
        """Close the file."""
        self.db.close()
