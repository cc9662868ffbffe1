"""Server-sent events from one shared poller: one SQLite read per tick, off the event loop.

Every ``/events`` stream subscribes its run to :class:`RunPoller`. One task reads the
status and progress of every watched run in a single query every ``SSE_POLL_S``, in a
worker thread, and wakes the streams; so 300 streams on one run cost one small query a
tick, not 300 on the event loop. Each key may hold at most ``max_per_key`` streams
(429 above).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections import Counter
from collections.abc import AsyncIterator

from fastapi import HTTPException

from .limits import RETRY_AFTER_S
from .status import FINAL
from .store import Store
from .views import run_summary

__all__ = ["RunPoller", "SSE_POLL_S", "SSE_HEARTBEAT_S"]

SSE_POLL_S = 0.25
SSE_HEARTBEAT_S = 15.0


class RunPoller:
    """Watches the runs that streams follow; :meth:`events` is one stream.

    Parameters
    ----------
    store : Store
    max_per_key : int
        Streams one key may hold open at once.
    """

    def __init__(self, store: Store, max_per_key: int):
        self.store = store
        self.max_per_key = max_per_key
        self._watchers: Counter[str] = Counter()
        self._per_key: Counter[str] = Counter()
        self._states: dict[str, tuple[str, float]] = {}
        self._tick = asyncio.Event()
        self._task: asyncio.Task | None = None

    def check(self, owner: str) -> None:
        """429 when ``owner`` holds its limit of streams already."""
        if self._per_key[owner] >= self.max_per_key:
            raise HTTPException(
                429,
                f"event streams: this key holds {self._per_key[owner]} open streams, "
                f"its limit (DDC_MAX_STREAMS_PER_KEY = {self.max_per_key})",
                headers={"Retry-After": str(RETRY_AFTER_S)},
            )

    async def events(self, run_id: str, owner: str) -> AsyncIterator[str]:
        """``progress`` events while the run changes, then one ``state`` event; the stream
        counts against ``owner``'s limit while it is open."""
        self._per_key[owner] += 1
        self._watchers[run_id] += 1
        if self._task is None:
            self._task = asyncio.create_task(self._poll())
        try:
            async for event in self._follow(run_id):
                yield event
        finally:
            self._watchers[run_id] -= 1
            if not self._watchers[run_id]:
                del self._watchers[run_id]
                self._states.pop(run_id, None)
            self._per_key[owner] -= 1

    async def _follow(self, run_id: str) -> AsyncIterator[str]:
        last = None
        quiet_s = 0.0
        while True:
            await self._tick.wait()
            state = self._states.get(run_id)
            if state is None:  # subscribed during a read, or deleted
                if await asyncio.to_thread(self.store.get_run, run_id) is None:
                    return
                continue
            status, progress = state
            if status in FINAL:
                row = await asyncio.to_thread(self.store.get_run, run_id)
                if row is not None:
                    yield _sse("state", run_summary(row).model_dump_json())
                return
            now = (status, round(progress, 4))
            if now != last:
                last, quiet_s = now, 0.0
                payload = {"id": run_id, "status": status, "progress": progress}
                yield _sse("progress", json.dumps(payload))
            elif quiet_s >= SSE_HEARTBEAT_S:
                quiet_s = 0.0
                yield ": keep-alive\n\n"
            quiet_s += SSE_POLL_S

    async def _poll(self) -> None:
        while True:
            if not self._watchers:
                self._task = None
                return
            watched = list(self._watchers)
            states = await asyncio.to_thread(self.store.states_of, watched)
            self._states = {r: states[r] for r in self._watchers if r in states}
            tick, self._tick = self._tick, asyncio.Event()
            tick.set()
            await asyncio.sleep(SSE_POLL_S)

    async def close(self) -> None:
        """Stop the poller (at shutdown)."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task


def _sse(event: str, data: str) -> str:
    return f"event: {event}\ndata: {data}\n\n"
