"""Admission of a submit: the per-key queue limit and the per-key storage quota.

What a key stores (configs, metrics, time series, sweep bases) is kept up to date by the
store in the same transactions as the rows; its active runs and its bytes come from one
indexed read (:meth:`Store.active_and_bytes`). A key at or over
``DDC_STORAGE_QUOTA_BYTES`` may still read, cancel and delete, but submits nothing until
it deletes finished runs or sweeps (507).
"""

from __future__ import annotations

from fastapi import HTTPException

from .limits import check_queue
from .store import Store

__all__ = ["StorageQuota"]


class StorageQuota:
    """Checks submits against ``quota_bytes`` (0: no quota) and the queue limit."""

    def __init__(self, store: Store, quota_bytes: int):
        self.store = store
        self.quota_bytes = quota_bytes

    def check_submit(self, owner: str, new: int, max_queued: int) -> None:
        """429 when ``new`` more runs would pass ``max_queued`` active runs of ``owner``;
        507 when ``owner`` stores its quota or more."""
        active, used = self.store.active_and_bytes(owner)
        check_queue(active, new, max_queued)
        if self.quota_bytes and used >= self.quota_bytes:
            raise HTTPException(
                507,
                f"storage quota: this key stores {used} bytes, at or over its quota of "
                f"{self.quota_bytes} bytes (DDC_STORAGE_QUOTA_BYTES); delete finished runs "
                f"or sweeps (DELETE /v1/runs/{{id}}, DELETE /v1/sweeps/{{id}})",
            )
