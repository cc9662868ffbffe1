"""The per-key storage quota: 507 naming it when a key stores more than its share.

What a key stores (configs, metrics, time series, sweep bases: :meth:`Store.owner_bytes`)
is summed in SQL and kept for :data:`USAGE_TTL_S`, so a burst of submits costs one sum a
second per key, not one each. A key at or over ``DDC_STORAGE_QUOTA_BYTES`` may still
read, cancel and delete, but submits nothing until it deletes finished runs or sweeps.
"""

from __future__ import annotations

import threading
import time

from fastapi import HTTPException

from .store import Store

__all__ = ["StorageQuota", "USAGE_TTL_S"]

USAGE_TTL_S = 1.0


class StorageQuota:
    """Checks submits against ``quota_bytes`` (0: no quota).

    Parameters
    ----------
    store : Store
    quota_bytes : int
    clock : callable
        Monotonic seconds (tests inject their own).
    """

    def __init__(self, store: Store, quota_bytes: int, clock=time.monotonic):
        self.store = store
        self.quota_bytes = quota_bytes
        self.clock = clock
        self._seen: dict[str, tuple[float, int]] = {}
        self._lock = threading.Lock()

    def usage(self, owner: str) -> int:
        """Bytes ``owner`` stores, at most :data:`USAGE_TTL_S` old."""
        with self._lock:
            at, used = self._seen.get(owner, (float("-inf"), 0))
            if self.clock() - at >= USAGE_TTL_S:
                used = self.store.owner_bytes(owner)
                self._seen[owner] = (self.clock(), used)
            return used

    def forget(self, owner: str) -> None:
        """Sum again at the next check (after a delete freed bytes)."""
        with self._lock:
            self._seen.pop(owner, None)

    def check(self, owner: str) -> None:
        """507 when ``owner`` stores its quota or more."""
        if not self.quota_bytes:
            return
        used = self.usage(owner)
        if used >= self.quota_bytes:
            raise HTTPException(
                507,
                f"storage quota: this key stores {used} bytes, at or over its quota of "
                f"{self.quota_bytes} bytes (DDC_STORAGE_QUOTA_BYTES); delete finished runs "
                f"or sweeps (DELETE /v1/runs/{{id}}, DELETE /v1/sweeps/{{id}})",
            )
