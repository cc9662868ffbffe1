"""The dispatcher: moves queued runs from the store onto the executor, stores outcomes.

One thread claims the oldest queued run whenever the executor has a free slot, so the
queue itself lives in SQLite and survives any crash. Finished futures are turned into
final run states here (see :func:`outcome_to_state`).
"""

from __future__ import annotations

import logging
import threading
from concurrent.futures import Future

from .executors import JobExecutor
from .store import Store

__all__ = ["Dispatcher", "outcome_to_state"]

log = logging.getLogger("ddc.server")

_STATUS = {"completed": "succeeded", "stroke_exceeded": "failed", "cancelled": "cancelled"}


def outcome_to_state(outcome: dict) -> dict:
    """Map simulate's status to the run's: completed -> succeeded, cancelled -> cancelled,
    stroke_exceeded -> failed with the message as error (metrics and series kept)."""
    status = _STATUS[outcome["status"]]
    return {"status": status, "message": outcome["message"],
            "error": outcome["message"] if status == "failed" else None,
            "stroke_exceeded": outcome["status"] == "stroke_exceeded",
            "metrics_json": outcome["metrics_json"], "npz": outcome["npz"]}


class Dispatcher:
    """Keeps ``executor.capacity()`` runs in flight; retries runs whose worker died.

    Parameters
    ----------
    store : Store
    executor : JobExecutor
    max_attempts : int
        Dispatches of one run before a lost worker fails it instead of retrying.
    """

    def __init__(self, store: Store, executor: JobExecutor, max_attempts: int):
        self.store = store
        self.executor = executor
        self.max_attempts = max_attempts
        self._inflight: dict[str, int] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="ddc-dispatcher", daemon=True)

    def start(self) -> None:
        """Start the dispatch thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop dispatching (runs in flight stay 'running' and are requeued on start)."""
        self._stopping.set()
        self._wake.set()
        self._thread.join(timeout=5)

    def wake(self) -> None:
        """Look at the queue now (after a submit or a finished run)."""
        self._wake.set()

    def cancel(self, run_id: str) -> None:
        """Tell the executor to stop ``run_id`` if it is in flight here."""
        with self._lock:
            inflight = run_id in self._inflight
        if inflight:
            self.executor.cancel(run_id)

    def _loop(self) -> None:
        while not self._stopping.is_set():
            self._wake.wait(timeout=1.0)
            self._wake.clear()
            try:
                self._fill()
            except Exception:  # keep dispatching whatever one bad moment did
                log.exception("dispatch failed")

    def _fill(self) -> None:
        while not self._stopping.is_set():
            with self._lock:
                if len(self._inflight) >= self.executor.capacity():
                    return
            run = self.store.claim_next()
            if run is None:
                return
            with self._lock:
                self._inflight[run["id"]] = run["attempt"]
            try:
                future = self.executor.submit(run)
            except Exception as exc:
                self._finish_error(run["id"], run["attempt"], exc)
                continue
            future.add_done_callback(
                lambda f, run_id=run["id"], attempt=run["attempt"]: self._done(run_id, attempt, f))

    def _done(self, run_id: str, attempt: int, future: Future) -> None:
        try:
            outcome = future.result()
            self.store.finish_run(run_id, attempt, **outcome_to_state(outcome))
        except self.executor.lost_errors as exc:
            self.executor.recover()
            if attempt < self.max_attempts:
                log.warning("run %s lost its worker (attempt %d); queued again", run_id, attempt)
                self.store.requeue_run(run_id, attempt)
            else:
                self.store.finish_run(run_id, attempt, "failed", error=(
                    f"worker process died on each of {attempt} attempts ({exc})"))
        except BaseException as exc:
            self._finish_error(run_id, attempt, exc)
        finally:
            with self._lock:
                self._inflight.pop(run_id, None)
            self._wake.set()

    def _finish_error(self, run_id: str, attempt: int, exc: BaseException) -> None:
        self.store.finish_run(run_id, attempt, "failed", error=f"{type(exc).__name__}: {exc}")
        with self._lock:
            self._inflight.pop(run_id, None)
        self._wake.set()
