"""The per-key storage quota: 507 naming it when a key stores more than its share.

What a key stores (configs, metrics, time series, sweep bases) is kept up to date by the
store in the same transactions as the rows (:meth:`Store.owner_bytes`, one indexed read).
A key at or over ``DDC_STORAGE_QUOTA_BYTES`` may still read, cancel and delete, but
submits nothing until it deletes finished runs or sweeps.
"""

from __future__ import annotations

from fastapi import HTTPException

from .store import Store

__all__ = ["StorageQuota"]


class StorageQuota:
    """Checks submits against ``quota_bytes`` (0: no quota)."""

    def __init__(self, store: Store, quota_bytes: int):
        self.store = store
        self.quota_bytes = quota_bytes

    def check(self, owner: str) -> None:
        """507 when ``owner`` stores its quota or more."""
        if not self.quota_bytes:
            return
        used = self.store.owner_bytes(owner)
        if used >= self.quota_bytes:
            raise HTTPException(
                507,
                f"storage quota: this key stores {used} bytes, at or over its quota of "
                f"{self.quota_bytes} bytes (DDC_STORAGE_QUOTA_BYTES); delete finished runs "
                f"or sweeps (DELETE /v1/runs/{{id}}, DELETE /v1/sweeps/{{id}})",
            )
