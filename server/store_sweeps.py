"""The sweep half of the store, and what a key stores: its bytes, and deleting them.

A mixin of :class:`server.store.Store`, which provides the connection
(:meth:`_conn`, :meth:`_transaction`); see that module for the schema and the rules.
"""

from __future__ import annotations

import json
import sqlite3
import time
import uuid
from contextlib import AbstractContextManager
from dataclasses import fields
from typing import Any

from .rows import RunRow, SweepRow
from .status import FINAL, ApiStatus

__all__ = ["SweepsAndStorage", "add_usage", "backfill_usage"]

Q, R = ApiStatus.QUEUED.value, ApiStatus.RUNNING.value
S, C = ApiStatus.SUCCEEDED.value, ApiStatus.CANCELLED.value
_FINAL = tuple(s.value for s in FINAL)
_FINAL_SQL = "(" + ", ".join("?" for _ in _FINAL) + ")"  # statuses are bound, never written
_SUMMARY = ", ".join(f.name for f in fields(RunRow) if f.name != "config_json")
_SWEEP = ", ".join(f.name for f in fields(SweepRow))


# What one run row stores (its series included), in bytes of SQLite's length(); the
# usage table keeps each owner's sum up to date in the same transactions as the rows.
_RUN_BYTES = (
    "COALESCE(length(r.config_json), 0) + COALESCE(length(r.metrics_json), 0) + "
    "COALESCE(length(r.overrides_json), 0) + "
    "COALESCE((SELECT length(t.npz) FROM timeseries t WHERE t.run_id = r.id), 0)"
)


def add_usage(conn: sqlite3.Connection, owner: str, delta: int) -> None:
    """Add ``delta`` bytes to what ``owner`` stores."""
    conn.execute(
        "INSERT INTO usage (owner, bytes) VALUES (?, ?) "
        "ON CONFLICT (owner) DO UPDATE SET bytes = bytes + excluded.bytes",
        (owner, delta),
    )


def backfill_usage(conn: sqlite3.Connection) -> None:
    """Sum every owner's bytes into an empty usage table (a store of an earlier version)."""
    if conn.execute("SELECT 1 FROM usage LIMIT 1").fetchone() is not None:
        return
    conn.execute(
        f"INSERT INTO usage (owner, bytes) SELECT owner, SUM(b) FROM ("
        f"SELECT r.owner AS owner, {_RUN_BYTES} AS b FROM runs r UNION ALL "
        f"SELECT owner, length(base_json) + length(grid_json) FROM sweeps) GROUP BY owner"
    )


class SweepsAndStorage:
    """Sweeps (create, show, cancel, list points) and stored bytes (sum, delete, expire)."""

    def _conn(self) -> sqlite3.Connection:
        raise NotImplementedError

    def _transaction(self) -> AbstractContextManager[sqlite3.Connection]:
        raise NotImplementedError

    # --- storage ----------------------------------------------------------------------

    def rename_owners(self, renames: dict[str, str]) -> int:
        """Give ``old`` owner's runs and sweeps to ``new``, for each pair; rows moved."""
        moved = 0
        with self._transaction() as conn:
            for old, new in renames.items():
                used = conn.execute("SELECT bytes FROM usage WHERE owner = ?", (old,)).fetchone()
                if used is not None:
                    add_usage(conn, new, used[0])
                    conn.execute("DELETE FROM usage WHERE owner = ?", (old,))
                for table in ("runs", "sweeps"):
                    moved += conn.execute(
                        f"UPDATE {table} SET owner = ? WHERE owner = ?", (new, old)
                    ).rowcount
        return moved

    def owner_bytes(self, owner: str) -> int:
        """What ``owner`` stores: configs, overrides, metrics, series and sweep bases."""
        row = self._conn().execute("SELECT bytes FROM usage WHERE owner = ?", (owner,)).fetchone()
        return int(row[0]) if row else 0

    def delete_run(self, run_id: str) -> bool:
        """Delete a finished run that is no sweep point, with its series; False if none."""
        with self._transaction() as conn:
            row = conn.execute(
                f"SELECT r.owner, {_RUN_BYTES} FROM runs r WHERE r.id = ? AND "
                f"r.sweep_id IS NULL AND r.status IN {_FINAL_SQL}",
                (run_id, *_FINAL),
            ).fetchone()
            if row is None:
                return False
            conn.execute("DELETE FROM timeseries WHERE run_id = ?", (run_id,))
            conn.execute("DELETE FROM runs WHERE id = ?", (run_id,))
            add_usage(conn, row[0], -row[1])
        return True

    def delete_sweep(self, sweep_id: str) -> bool:
        """Delete a sweep whose points are all finished, with their series; False if not."""
        with self._transaction() as conn:
            active = conn.execute(
                f"SELECT COUNT(*) FROM runs WHERE sweep_id = ? AND status NOT IN {_FINAL_SQL}",
                (sweep_id, *_FINAL),
            ).fetchone()[0]
            sweep = conn.execute(
                "SELECT owner, length(base_json) + length(grid_json) FROM sweeps WHERE id = ?",
                (sweep_id,),
            ).fetchone()
            if active or sweep is None:
                return False
            points = conn.execute(
                f"SELECT COALESCE(SUM({_RUN_BYTES}), 0) FROM runs r WHERE r.sweep_id = ?",
                (sweep_id,),
            ).fetchone()[0]
            conn.execute(
                "DELETE FROM timeseries WHERE run_id IN (SELECT id FROM runs WHERE sweep_id = ?)",
                (sweep_id,),
            )
            conn.execute("DELETE FROM runs WHERE sweep_id = ?", (sweep_id,))
            conn.execute("DELETE FROM sweeps WHERE id = ?", (sweep_id,))
            add_usage(conn, sweep[0], -(sweep[1] + points))
        return True

    def delete_finished_before(self, epoch_s: float) -> int:
        """Delete runs finished before ``epoch_s`` (and sweeps whose every point was).

        Returns
        -------
        int : the number of runs deleted.
        """
        old_sweeps = [
            r[0]
            for r in self._conn()
            .execute(
                f"SELECT sweep_id FROM runs WHERE sweep_id IS NOT NULL GROUP BY sweep_id "
                f"HAVING SUM(status NOT IN {_FINAL_SQL}) = 0 AND MAX(finished_at) < ?",
                (*_FINAL, epoch_s),
            )
            .fetchall()
        ]
        deleted = 0
        for sweep_id in old_sweeps:
            total = len(self.sweep_points(sweep_id))
            deleted += total if self.delete_sweep(sweep_id) else 0
        with self._transaction() as conn:
            where = f"sweep_id IS NULL AND status IN {_FINAL_SQL} AND finished_at < ?"
            for owner, freed in conn.execute(
                f"SELECT r.owner, SUM({_RUN_BYTES}) FROM runs r WHERE {where} GROUP BY r.owner",
                (*_FINAL, epoch_s),
            ).fetchall():
                add_usage(conn, owner, -freed)
            conn.execute(
                f"DELETE FROM timeseries WHERE run_id IN (SELECT id FROM runs WHERE {where})",
                (*_FINAL, epoch_s),
            )
            deleted += conn.execute(f"DELETE FROM runs WHERE {where}", (*_FINAL, epoch_s)).rowcount
        return deleted

    # --- sweeps -----------------------------------------------------------------------

    def create_sweep(
        self, owner: str, base_json: str, grid: dict | list, overrides: list[dict]
    ) -> str:
        """Insert a sweep (its base once) and one queued run per point's ``overrides``."""
        sweep_id = "swp_" + uuid.uuid4().hex
        now = time.time()
        grid_json = json.dumps(grid)
        points = [json.dumps(ov) for ov in overrides]
        with self._transaction() as conn:
            conn.execute(
                "INSERT INTO sweeps (id, owner, created_at, base_json, grid_json, total)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (sweep_id, owner, now, base_json, grid_json, len(overrides)),
            )
            conn.executemany(
                "INSERT INTO runs (id, owner, status, created_at, sweep_id, sweep_index, "
                "overrides_json) VALUES (?, ?, ?, ?, ?, ?, ?)",
                [
                    ("run_" + uuid.uuid4().hex, owner, Q, now, sweep_id, i, ov)
                    for i, ov in enumerate(points)
                ],
            )
            add_usage(conn, owner, len(base_json) + len(grid_json) + sum(map(len, points)))
        return sweep_id

    def get_sweep(self, sweep_id: str, owner: str | None = None) -> SweepRow | None:
        """The sweep row (only if ``owner`` owns it, when given)."""
        sql = f"SELECT {_SWEEP} FROM sweeps WHERE id = ?"
        args: list[Any] = [sweep_id]
        if owner is not None:
            sql += " AND owner = ?"
            args.append(owner)
        row = self._conn().execute(sql, args).fetchone()
        return None if row is None else SweepRow(**dict(row))

    def cancel_sweep(self, sweep_id: str) -> list[str]:
        """Cancel every queued point of a sweep and flag its running ones.

        Returns
        -------
        list of str : the ids of the points running now (their workers must be told).
        """
        now = time.time()
        with self._transaction() as conn:
            conn.execute(
                "UPDATE runs SET status = ?, finished_at = ?, "
                "message = 'cancelled before it started' WHERE sweep_id = ? AND status = ?",
                (C, now, sweep_id, Q),
            )
            conn.execute(
                "UPDATE runs SET cancel_requested = 1 WHERE sweep_id = ? AND status = ?",
                (sweep_id, R),
            )
            rows = conn.execute(
                "SELECT id FROM runs WHERE sweep_id = ? AND status = ?", (sweep_id, R)
            ).fetchall()
        return [r[0] for r in rows]

    def sweep_points(self, sweep_id: str) -> list[RunRow]:
        """The run summaries of a sweep in grid order."""
        rows = (
            self._conn()
            .execute(
                f"SELECT {_SUMMARY} FROM runs WHERE sweep_id = ? ORDER BY sweep_index", (sweep_id,)
            )
            .fetchall()
        )
        return [RunRow(**dict(r)) for r in rows]
