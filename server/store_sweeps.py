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

__all__ = ["SweepsAndStorage"]

Q, R = ApiStatus.QUEUED.value, ApiStatus.RUNNING.value
S, C = ApiStatus.SUCCEEDED.value, ApiStatus.CANCELLED.value
_FINAL = tuple(s.value for s in FINAL)
_FINAL_SQL = "(" + ", ".join("?" for _ in _FINAL) + ")"  # statuses are bound, never written
_SUMMARY = ", ".join(f.name for f in fields(RunRow) if f.name != "config_json")
_SWEEP = ", ".join(f.name for f in fields(SweepRow))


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
                for table in ("runs", "sweeps"):
                    moved += conn.execute(
                        f"UPDATE {table} SET owner = ? WHERE owner = ?", (new, old)
                    ).rowcount
        return moved

    def owner_bytes(self, owner: str) -> int:
        """What ``owner`` stores: configs, overrides, metrics, series and sweep bases."""
        conn = self._conn()
        runs = conn.execute(
            "SELECT COALESCE(SUM(COALESCE(length(config_json), 0) + "
            "COALESCE(length(metrics_json), 0) + COALESCE(length(overrides_json), 0)), 0) "
            "FROM runs WHERE owner = ?",
            (owner,),
        ).fetchone()[0]
        series = conn.execute(
            "SELECT COALESCE(SUM(length(t.npz)), 0) FROM timeseries t "
            "JOIN runs r ON r.id = t.run_id WHERE r.owner = ?",
            (owner,),
        ).fetchone()[0]
        sweeps = conn.execute(
            "SELECT COALESCE(SUM(length(base_json) + length(grid_json)), 0) FROM sweeps "
            "WHERE owner = ?",
            (owner,),
        ).fetchone()[0]
        return int(runs + series + sweeps)

    def delete_run(self, run_id: str) -> bool:
        """Delete a finished run that is no sweep point, with its series; False if none."""
        with self._transaction() as conn:
            cur = conn.execute(
                f"DELETE FROM runs WHERE id = ? AND sweep_id IS NULL AND status IN {_FINAL_SQL}",
                (run_id, *_FINAL),
            )
            if cur.rowcount:
                conn.execute("DELETE FROM timeseries WHERE run_id = ?", (run_id,))
        return bool(cur.rowcount)

    def delete_sweep(self, sweep_id: str) -> bool:
        """Delete a sweep whose points are all finished, with their series; False if not."""
        with self._transaction() as conn:
            active = conn.execute(
                f"SELECT COUNT(*) FROM runs WHERE sweep_id = ? AND status NOT IN {_FINAL_SQL}",
                (sweep_id, *_FINAL),
            ).fetchone()[0]
            if active:
                return False
            conn.execute(
                "DELETE FROM timeseries WHERE run_id IN (SELECT id FROM runs WHERE sweep_id = ?)",
                (sweep_id,),
            )
            conn.execute("DELETE FROM runs WHERE sweep_id = ?", (sweep_id,))
            cur = conn.execute("DELETE FROM sweeps WHERE id = ?", (sweep_id,))
        return bool(cur.rowcount)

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
        with self._transaction() as conn:
            conn.execute(
                "INSERT INTO sweeps (id, owner, created_at, base_json, grid_json, total)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (sweep_id, owner, now, base_json, json.dumps(grid), len(overrides)),
            )
            conn.executemany(
                "INSERT INTO runs (id, owner, status, created_at, sweep_id, sweep_index, "
                "overrides_json) VALUES (?, ?, ?, ?, ?, ?, ?)",
                [
                    ("run_" + uuid.uuid4().hex, owner, Q, now, sweep_id, i, json.dumps(ov))
                    for i, ov in enumerate(overrides)
                ],
            )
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
