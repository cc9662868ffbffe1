"""The SQLite store (WAL): runs, sweeps and results; the single source of truth.

The API process is the only writer: local workers report over pipes and Dask workers as
events, and the API writes them. Inside the process writes take a lock first: SQLite's
busy handler backs off in steps of up to 100 ms, so threads that queued on the file
itself would wait far longer than the writes take. A run row moves
queued -> running -> succeeded | failed | cancelled; ``attempt`` counts dispatches, and
worker writes carry it, so a stale worker can never overwrite a newer attempt. Statuses
are always bound as parameters (:class:`server.status.ApiStatus`), never written in SQL.

A sweep's base config is stored once, in its sweep row; its runs keep only their
overrides (``config_json`` is NULL). What each owner stores is kept in ``usage``; a single
run's config is counted there by a trigger, so that its submit is one statement. The
files are private to the service's user: the data folder is made 0700 and the database
files 0600.
"""

from __future__ import annotations

import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .fair_queue import FairQueue
from .rows import RunRow, SweepRow
from .status import ApiStatus
from .store_sweeps import _SUMMARY, C, Q, R, S, SweepsAndStorage, backfill_usage

__all__ = ["Store", "StoreError", "RunRow", "SweepRow"]


_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    owner TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    config_json TEXT,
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
CREATE INDEX IF NOT EXISTS runs_status_owner ON runs (status, owner, seq);
CREATE INDEX IF NOT EXISTS runs_owner ON runs (owner, seq);
CREATE INDEX IF NOT EXISTS runs_sweep ON runs (sweep_id, sweep_index);
CREATE TABLE IF NOT EXISTS timeseries (
    run_id TEXT PRIMARY KEY,
    npz BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS usage (
    owner TEXT PRIMARY KEY,
    bytes INTEGER NOT NULL
);
CREATE TRIGGER IF NOT EXISTS runs_usage AFTER INSERT ON runs
    WHEN NEW.config_json IS NOT NULL BEGIN
    INSERT INTO usage (owner, bytes) VALUES (NEW.owner, length(NEW.config_json))
        ON CONFLICT (owner) DO UPDATE SET bytes = bytes + excluded.bytes;
END;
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


class StoreError(OSError):
    """The database file cannot be used (corrupt, not SQLite, unreadable)."""


_FULL = _SUMMARY + ", config_json"


def _run(row: sqlite3.Row | None) -> RunRow | None:
    return None if row is None else RunRow(**dict(row))


def _private_folder(folder: Path, database: Path) -> None:
    """Create ``folder`` 0700; an existing one is made 0700 only when it is ours already
    (it holds the database), never a shared folder such as /tmp."""
    if not folder.exists():
        folder.mkdir(parents=True, mode=0o700)
        os.chmod(folder, 0o700)  # mkdir's mode is masked by the umask
    elif database.exists() and folder.stat().st_mode & 0o077:
        os.chmod(folder, 0o700)


class Store(SweepsAndStorage):
    """Typed access to the SQLite file at ``path``; one connection per thread.

    Parameters
    ----------
    path : Path
        The database file; its folder is created (0700) when missing.

    Raises
    ------
    StoreError
        One line naming the file, when it is not a healthy SQLite database.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._local = threading.local()
        self._write_lock = threading.Lock()
        self._fair = FairQueue()
        _private_folder(self.path.parent, self.path)
        if not self.path.exists():
            os.close(os.open(self.path, os.O_CREAT | os.O_WRONLY, 0o600))
        try:
            conn = self._conn()
            check = conn.execute("PRAGMA quick_check").fetchone()[0]
            if check != "ok":
                raise sqlite3.DatabaseError(check)
            with self._write_lock:
                conn.executescript(_SCHEMA)
            with self._transaction() as tx:
                backfill_usage(tx)
        except sqlite3.DatabaseError as exc:
            self.close()
            raise StoreError(
                f"data_dir: {self.path} is not a usable SQLite database "
                f"({exc}); move it away or restore a backup"
            ) from None
        for suffix in ("", "-wal", "-shm"):
            sibling = Path(f"{self.path}{suffix}")
            if sibling.exists():
                os.chmod(sibling, 0o600)

    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(
                self.path, timeout=30.0, isolation_level=None, check_same_thread=False
            )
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
    def _transaction(self) -> Iterator[sqlite3.Connection]:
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

    def checkpoint(self) -> None:
        """Move the WAL into the database file and empty it (on a clean stop)."""
        self._write("PRAGMA wal_checkpoint(TRUNCATE)")

    # --- runs -------------------------------------------------------------------------

    def create_run(
        self, owner: str, config_json: str, idempotency_key: str | None = None
    ) -> tuple[RunRow, bool]:
        """Insert a queued run; with a known ``idempotency_key``, return that run instead.

        Returns
        -------
        (run, created) : the run row and whether it is new.
        """
        run_id = "run_" + uuid.uuid4().hex
        try:
            with self._write_lock:  # one statement: its trigger adds the config's bytes
                row = (
                    self._conn()
                    .execute(
                        "INSERT INTO runs (id, owner, status, config_json, created_at, "
                        f"idempotency_key) VALUES (?, ?, ?, ?, ?, ?) RETURNING {_FULL}",
                        (run_id, owner, Q, config_json, time.time(), idempotency_key),
                    )
                    .fetchall()
                )
        except sqlite3.IntegrityError:
            found = self.find_idempotent(owner, idempotency_key or "")
            assert found is not None
            return found, False
        return RunRow(**dict(row[0])), True

    def find_idempotent(self, owner: str, idempotency_key: str) -> RunRow | None:
        """The run ``owner`` submitted with ``idempotency_key``, if any."""
        return _run(
            self._conn()
            .execute(
                f"SELECT {_FULL} FROM runs WHERE owner = ? AND idempotency_key = ?",
                (owner, idempotency_key),
            )
            .fetchone()
        )

    def get_run(self, run_id: str, owner: str | None = None) -> RunRow | None:
        """The run ``run_id`` with its config (only if ``owner`` owns it, when given)."""
        sql = f"SELECT {_FULL} FROM runs WHERE id = ?"
        args: list[Any] = [run_id]
        if owner is not None:
            sql += " AND owner = ?"
            args.append(owner)
        return _run(self._conn().execute(sql, args).fetchone())

    def states_of(self, run_ids: list[str]) -> dict[str, tuple[str, float]]:
        """Run id -> (status, progress) of those of ``run_ids`` that exist."""
        found: dict[str, tuple[str, float]] = {}
        conn = self._conn()
        for i in range(0, len(run_ids), 500):
            chunk = run_ids[i : i + 500]
            marks = ", ".join("?" for _ in chunk)
            for run_id, status, progress in conn.execute(
                f"SELECT id, status, progress FROM runs WHERE id IN ({marks})", chunk
            ):
                found[run_id] = (status, progress)
        return found

    def list_runs(
        self,
        owner: str | None,
        status: str | None = None,
        limit: int = 50,
        before_seq: int | None = None,
        sweep_id: str | None = None,
    ) -> tuple[list[RunRow], int]:
        """Newest first: a page of at most ``limit`` run summaries older than ``before_seq``.

        Returns
        -------
        (rows, count) : the page (without configs) and the number of all matching runs.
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
            f"SELECT {_SUMMARY} FROM runs{page_clause} ORDER BY seq DESC LIMIT ?",
            page_args + [limit],
        ).fetchall()
        return [RunRow(**dict(r)) for r in rows], count

    def active_and_bytes(self, owner: str) -> tuple[int, int]:
        """Queued plus running runs of ``owner``, and the bytes it stores (one read)."""
        active, stored = (
            self._conn()
            .execute(
                "SELECT (SELECT COUNT(*) FROM runs WHERE owner = ? AND status IN (?, ?)), "
                "(SELECT bytes FROM usage WHERE owner = ?)",
                (owner, Q, R, owner),
            )
            .fetchone()
        )
        return active, stored or 0

    def status_counts(self, owner: str | None = None) -> dict[str, int]:
        """Runs per status (of ``owner``, when given)."""
        sql, args = "SELECT status, COUNT(*) FROM runs", []
        if owner is not None:
            sql, args = sql + " WHERE owner = ?", [owner]
        found = dict(self._conn().execute(sql + " GROUP BY status", args).fetchall())
        return {s.value: found.get(s.value, 0) for s in ApiStatus}

    def queued_by_owner(self) -> dict[str, int]:
        """Queued runs per owner."""
        return dict(
            self._conn()
            .execute("SELECT owner, COUNT(*) FROM runs WHERE status = ? GROUP BY owner", (Q,))
            .fetchall()
        )

    def request_cancel(self, run_id: str) -> RunRow | None:
        """Cancel a queued run at once; flag a running one for its worker to stop."""
        self._write(
            "UPDATE runs SET status = ?, finished_at = ?, "
            "message = 'cancelled before it started' WHERE id = ? AND status = ?",
            (C, time.time(), run_id, Q),
        )
        self._write("UPDATE runs SET cancel_requested = 1 WHERE id = ? AND status = ?", (run_id, R))
        return self.get_run(run_id)

    def claim_next(self, max_running: int | None = None) -> RunRow | None:
        """Mark the next queued run running (attempt + 1) and return it, or None.

        The next run is chosen fairly between owners (:class:`server.fair_queue.FairQueue`)
        among those with fewer than ``max_running`` runs running (when given).
        """
        with self._transaction() as conn:
            running = dict(
                conn.execute(
                    "SELECT owner, COUNT(*) FROM runs WHERE status = ? GROUP BY owner", (R,)
                ).fetchall()
            )
            heads = {
                o: s
                for o, s in conn.execute(
                    "SELECT owner, MIN(seq) FROM runs WHERE status = ? GROUP BY owner", (Q,)
                ).fetchall()
                if max_running is None or running.get(o, 0) < max_running
            }
            if not heads:
                return None
            owner, seq = self._fair.pick(heads, running)
            conn.execute(
                "UPDATE runs SET status = ?, attempt = attempt + 1, started_at = ?, "
                "progress = 0, worker = NULL WHERE seq = ?",
                (R, time.time(), seq),
            )
            row = conn.execute(f"SELECT {_FULL} FROM runs WHERE seq = ?", (seq,)).fetchone()
        return _run(row)

    def set_progress(self, run_id: str, attempt: int, progress: float) -> None:
        """Record a running attempt's progress (ignored for any other attempt)."""
        self._write(
            "UPDATE runs SET progress = ? WHERE id = ? AND attempt = ? AND status = ?",
            (progress, run_id, attempt, R),
        )

    def mark_worker(self, run_id: str, attempt: int, worker: str) -> None:
        """Record which worker (host:pid or Dask address) started ``attempt``, and when."""
        self._write(
            "UPDATE runs SET worker = ?, started_at = ? WHERE id = ? AND attempt = ? "
            "AND status = ?",
            (worker, time.time(), run_id, attempt, R),
        )

    def finish_run(
        self,
        run_id: str,
        attempt: int,
        status: ApiStatus,
        *,
        error: str | None = None,
        message: str | None = None,
        stroke_exceeded: bool = False,
        metrics_json: str | None = None,
        npz: bytes | None = None,
    ) -> bool:
        """Store the outcome of ``attempt``; False when that attempt is no longer current."""
        with self._transaction() as conn:
            cur = conn.execute(
                "UPDATE runs SET status = ?, error = ?, message = ?, stroke_exceeded = ?, "
                "metrics_json = ?, finished_at = ?, progress = CASE WHEN ? = ? "
                "THEN 1.0 ELSE progress END WHERE id = ? AND attempt = ? AND status = ?",
                (
                    status.value,
                    error,
                    message,
                    int(stroke_exceeded),
                    metrics_json,
                    time.time(),
                    status.value,
                    S,
                    run_id,
                    attempt,
                    R,
                ),
            )
            if cur.rowcount and npz is not None:
                conn.execute(
                    "INSERT OR REPLACE INTO timeseries (run_id, npz) VALUES (?, ?)", (run_id, npz)
                )
            if cur.rowcount:
                conn.execute(
                    "INSERT INTO usage (owner, bytes) SELECT owner, ? FROM runs WHERE id = ? "
                    "ON CONFLICT (owner) DO UPDATE SET bytes = bytes + excluded.bytes",
                    (len(metrics_json or "") + len(npz or b""), run_id),
                )
        return bool(cur.rowcount)

    def requeue_run(self, run_id: str, attempt: int, refund: bool = False) -> bool:
        """Put a running ``attempt`` back in the queue (its worker died); ``refund`` gives
        the attempt back (the worker died before it started the run)."""
        cur = self._write(
            "UPDATE runs SET status = ?, progress = 0, attempt = attempt - ?, worker = NULL, "
            "started_at = NULL WHERE id = ? AND attempt = ? AND status = ?",
            (Q, int(refund), run_id, attempt, R),
        )
        return bool(cur.rowcount)

    def recover(self) -> int:
        """After a crash: runs left running are queued again (or cancelled, if asked).

        Returns
        -------
        int : the number of runs put back in the queue.
        """
        self._write(
            "UPDATE runs SET status = ?, finished_at = ?, "
            "message = 'cancelled while the server was down' "
            "WHERE status = ? AND cancel_requested = 1",
            (C, time.time(), R),
        )
        return self._write(
            "UPDATE runs SET status = ?, progress = 0 WHERE status = ?", (Q, R)
        ).rowcount

    def timeseries_npz(self, run_id: str) -> bytes | None:
        """The stored npz bytes of a run's time series, if any."""
        row = (
            self._conn()
            .execute("SELECT npz FROM timeseries WHERE run_id = ?", (run_id,))
            .fetchone()
        )
        return bytes(row[0]) if row else None
