"""The SQLite store (WAL): runs, sweeps and results; the single source of truth.

The API process is the only writer: local workers send progress over a queue and Dask
workers as events, and the API writes them (workers only read the cancel flag). Inside
the process writes take a lock first: SQLite's busy handler backs off in steps of up to
100 ms, so threads that queued on the file itself would wait far longer than the writes
take. A run row moves
queued -> running -> succeeded | failed | cancelled; ``attempt`` counts dispatches, and
worker writes carry it, so a stale worker can never overwrite a newer attempt.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["Store", "ACTIVE_STATUSES", "FINAL_STATUSES", "RUN_STATUSES"]

RUN_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
ACTIVE_STATUSES = ("queued", "running")
FINAL_STATUSES = ("succeeded", "failed", "cancelled")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    owner TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    config_json TEXT NOT NULL,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    error TEXT,
    message TEXT,
    stroke_exceeded INTEGER NOT NULL DEFAULT 0,
    metrics_json TEXT,
    idempotency_key TEXT,
    sweep_id TEXT,
    sweep_index INTEGER,
    overrides_json TEXT,
    worker TEXT,
    attempt INTEGER NOT NULL DEFAULT 0,
    cancel_requested INTEGER NOT NULL DEFAULT 0
);
CREATE UNIQUE INDEX IF NOT EXISTS runs_idempotency
    ON runs (owner, idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS runs_status ON runs (status, seq);
CREATE INDEX IF NOT EXISTS runs_owner ON runs (owner, seq);
CREATE INDEX IF NOT EXISTS runs_sweep ON runs (sweep_id, sweep_index);
CREATE TABLE IF NOT EXISTS timeseries (
    run_id TEXT PRIMARY KEY,
    npz BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS sweeps (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    owner TEXT NOT NULL,
    created_at REAL NOT NULL,
    base_json TEXT NOT NULL,
    grid_json TEXT NOT NULL,
    total INTEGER NOT NULL
);
"""

_RUN_COLUMNS = ("id, owner, status, progress, config_json, created_at, started_at, finished_at, "
                "error, message, stroke_exceeded, metrics_json, sweep_id, sweep_index, "
                "overrides_json, worker, attempt, cancel_requested, seq")


class Store:
    """Typed access to the SQLite file at ``path``; one connection per thread.

    Parameters
    ----------
    path : Path
        The database file; its folder is created when missing.
    create : bool
        Create the schema (the API process does; workers only open it).
    """

    def __init__(self, path: Path, create: bool = True):
        self.path = Path(path)
        self._local = threading.local()
        self._write_lock = threading.Lock()
        if create:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self._write_lock:
                self._conn().executescript(_SCHEMA)

    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None,
                                   check_same_thread=False)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute("PRAGMA busy_timeout=30000")
            self._local.conn = conn
        return conn

    def _write(self, sql: str, args: Iterable[Any] = ()) -> sqlite3.Cursor:
        with self._write_lock:
            return self._conn().execute(sql, tuple(args))

    @contextmanager
    def _transaction(self):
        """One write transaction (BEGIN IMMEDIATE .. COMMIT, ROLLBACK on error)."""
        with self._write_lock:
            conn = self._conn()
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def close(self) -> None:
        """Close this thread's connection."""
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None

    # --- runs -------------------------------------------------------------------------

    def create_run(self, owner: str, config_json: str,
                   idempotency_key: str | None = None) -> tuple[dict, bool]:
        """Insert a queued run; with a known ``idempotency_key``, return that run instead.

        Returns
        -------
        (run, created) : the run row and whether it is new.
        """
        run_id = "run_" + uuid.uuid4().hex
        try:
            self._write(
                "INSERT INTO runs (id, owner, status, config_json, created_at, idempotency_key)"
                " VALUES (?, ?, 'queued', ?, ?, ?)",
                (run_id, owner, config_json, time.time(), idempotency_key))
        except sqlite3.IntegrityError:
            return self.find_idempotent(owner, idempotency_key), False
        return self.get_run(run_id), True

    def find_idempotent(self, owner: str, idempotency_key: str) -> dict | None:
        """The run ``owner`` submitted with ``idempotency_key``, if any."""
        row = self._conn().execute(
            f"SELECT {_RUN_COLUMNS} FROM runs WHERE owner = ? AND idempotency_key = ?",
            (owner, idempotency_key)).fetchone()
        return dict(row) if row else None

    def get_run(self, run_id: str, owner: str | None = None) -> dict | None:
        """The run ``run_id`` (only if ``owner`` owns it, when given)."""
        sql = f"SELECT {_RUN_COLUMNS} FROM runs WHERE id = ?"
        args: list[Any] = [run_id]
        if owner is not None:
            sql += " AND owner = ?"
            args.append(owner)
        row = self._conn().execute(sql, args).fetchone()
        return dict(row) if row else None

    def list_runs(self, owner: str | None, status: str | None = None, limit: int = 50,
                  before_seq: int | None = None,
                  sweep_id: str | None = None) -> tuple[list[dict], int]:
        """Newest first: a page of at most ``limit`` runs older than ``before_seq``.

        Returns
        -------
        (rows, count) : the page and the number of all runs matching the filters.
        """
        where, args = [], []
        for column, value in (("owner", owner), ("status", status), ("sweep_id", sweep_id)):
            if value is not None:
                where.append(f"{column} = ?")
                args.append(value)
        clause = (" WHERE " + " AND ".join(where)) if where else ""
        conn = self._conn()
        count = conn.execute(f"SELECT COUNT(*) FROM runs{clause}", args).fetchone()[0]
        page_where = where + (["seq < ?"] if before_seq is not None else [])
        page_args = args + ([before_seq] if before_seq is not None else [])
        page_clause = (" WHERE " + " AND ".join(page_where)) if page_where else ""
        rows = conn.execute(
            f"SELECT {_RUN_COLUMNS} FROM runs{page_clause} ORDER BY seq DESC LIMIT ?",
            page_args + [limit]).fetchall()
        return [dict(r) for r in rows], count

    def count_active(self, owner: str) -> int:
        """Queued plus running runs of ``owner``."""
        return self._conn().execute(
            "SELECT COUNT(*) FROM runs WHERE owner = ? AND status IN ('queued', 'running')",
            (owner,)).fetchone()[0]

    def status_counts(self) -> tuple[int, int]:
        """(queued, running) over all owners."""
        rows = dict(self._conn().execute(
            "SELECT status, COUNT(*) FROM runs WHERE status IN ('queued', 'running') "
            "GROUP BY status").fetchall())
        return rows.get("queued", 0), rows.get("running", 0)

    def request_cancel(self, run_id: str) -> dict | None:
        """Cancel a queued run at once; flag a running one for its worker to stop."""
        self._write("UPDATE runs SET status = 'cancelled', finished_at = ?, "
                    "message = 'cancelled before it started' "
                    "WHERE id = ? AND status = 'queued'", (time.time(), run_id))
        self._write("UPDATE runs SET cancel_requested = 1 WHERE id = ? AND status = 'running'",
                    (run_id,))
        return self.get_run(run_id)

    def claim_next(self) -> dict | None:
        """Mark the oldest queued run running (attempt + 1) and return it, or None."""
        with self._transaction() as conn:
            row = conn.execute("SELECT id FROM runs WHERE status = 'queued' "
                               "ORDER BY seq LIMIT 1").fetchone()
            if row is not None:
                conn.execute("UPDATE runs SET status = 'running', attempt = attempt + 1, "
                             "started_at = ?, progress = 0, worker = NULL WHERE id = ?",
                             (time.time(), row["id"]))
        return None if row is None else self.get_run(row["id"])

    def set_progress(self, run_id: str, attempt: int, progress: float) -> None:
        """Record a running attempt's progress (ignored for any other attempt)."""
        self._write("UPDATE runs SET progress = ? WHERE id = ? AND attempt = ? "
                    "AND status = 'running'", (progress, run_id, attempt))

    def mark_worker(self, run_id: str, attempt: int, worker: str) -> None:
        """Record which worker (host:pid or Dask address) started ``attempt``, and when."""
        self._write("UPDATE runs SET worker = ?, started_at = ? WHERE id = ? AND attempt = ? "
                    "AND status = 'running'", (worker, time.time(), run_id, attempt))

    def cancel_requested(self, run_id: str) -> bool:
        """True once a DELETE asked this run to stop."""
        row = self._conn().execute("SELECT cancel_requested FROM runs WHERE id = ?",
                                   (run_id,)).fetchone()
        return bool(row and row[0])

    def finish_run(self, run_id: str, attempt: int, status: str, *, error: str | None = None,
                   message: str | None = None, stroke_exceeded: bool = False,
                   metrics_json: str | None = None, npz: bytes | None = None) -> bool:
        """Store the outcome of ``attempt``; False when that attempt is no longer current."""
        with self._transaction() as conn:
            cur = conn.execute(
                "UPDATE runs SET status = ?, error = ?, message = ?, stroke_exceeded = ?, "
                "metrics_json = ?, finished_at = ?, progress = CASE WHEN ? = 'succeeded' "
                "THEN 1.0 ELSE progress END WHERE id = ? AND attempt = ? AND status = 'running'",
                (status, error, message, int(stroke_exceeded), metrics_json, time.time(),
                 status, run_id, attempt))
            if cur.rowcount and npz is not None:
                conn.execute("INSERT OR REPLACE INTO timeseries (run_id, npz) VALUES (?, ?)",
                             (run_id, npz))
        return bool(cur.rowcount)

    def requeue_run(self, run_id: str, attempt: int) -> bool:
        """Put a running ``attempt`` back in the queue (its worker died)."""
        cur = self._write("UPDATE runs SET status = 'queued', progress = 0 WHERE id = ? "
                          "AND attempt = ? AND status = 'running'", (run_id, attempt))
        return bool(cur.rowcount)

    def recover(self) -> int:
        """After a crash: runs left running are queued again (or cancelled, if asked).

        Returns
        -------
        int : the number of runs put back in the queue.
        """
        now = time.time()
        self._write("UPDATE runs SET status = 'cancelled', finished_at = ?, "
                    "message = 'cancelled while the server was down' "
                    "WHERE status = 'running' AND cancel_requested = 1", (now,))
        return self._write("UPDATE runs SET status = 'queued', progress = 0 "
                           "WHERE status = 'running'").rowcount

    def timeseries_npz(self, run_id: str) -> bytes | None:
        """The stored npz bytes of a run's time series, if any."""
        row = self._conn().execute("SELECT npz FROM timeseries WHERE run_id = ?",
                                   (run_id,)).fetchone()
        return bytes(row[0]) if row else None

    # --- sweeps -----------------------------------------------------------------------

    def create_sweep(self, owner: str, base_json: str, grid: dict | list,
                     points: list[tuple[dict, str]]) -> str:
        """Insert a sweep and one queued run per (overrides, config_json) point."""
        sweep_id = "swp_" + uuid.uuid4().hex
        now = time.time()
        with self._transaction() as conn:
            conn.execute("INSERT INTO sweeps (id, owner, created_at, base_json, grid_json, total)"
                         " VALUES (?, ?, ?, ?, ?, ?)",
                         (sweep_id, owner, now, base_json, json.dumps(grid), len(points)))
            conn.executemany(
                "INSERT INTO runs (id, owner, status, config_json, created_at, sweep_id, "
                "sweep_index, overrides_json) VALUES (?, ?, 'queued', ?, ?, ?, ?, ?)",
                [("run_" + uuid.uuid4().hex, owner, cfg, now, sweep_id, i, json.dumps(ov))
                 for i, (ov, cfg) in enumerate(points)])
        return sweep_id

    def get_sweep(self, sweep_id: str, owner: str | None = None) -> dict | None:
        """The sweep row (only if ``owner`` owns it, when given)."""
        sql = "SELECT id, owner, created_at, base_json, grid_json, total FROM sweeps WHERE id = ?"
        args: list[Any] = [sweep_id]
        if owner is not None:
            sql += " AND owner = ?"
            args.append(owner)
        row = self._conn().execute(sql, args).fetchone()
        return dict(row) if row else None

    def sweep_points(self, sweep_id: str) -> list[dict]:
        """The runs of a sweep in grid order."""
        rows = self._conn().execute(
            f"SELECT {_RUN_COLUMNS} FROM runs WHERE sweep_id = ? ORDER BY sweep_index",
            (sweep_id,)).fetchall()
        return [dict(r) for r in rows]
