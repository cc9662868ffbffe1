"""The dispatcher: moves queued runs from the store onto the executor, stores outcomes.

One thread claims the next queued run (fairly between keys, see ``server.fair_queue``,
and never beyond a key's cap on running runs) whenever the executor has a free slot, so
the queue itself lives in SQLite and survives any crash. The same thread stops a run past
its wall-clock limit through the executor's cancel (a local worker that does not stop is
killed); such a run ends ``timed_out``. Finished futures are turned into final run
states here (:func:`finish_state`).
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, replace

from ddc_core.status import RunStatus

from .executors import JobExecutor
from .status import ApiStatus, from_core_status
from .store import RunRow, Store
from .worker import Job, RunOutcome

__all__ = ["Dispatcher", "FinishState", "finish_state", "job_of"]

log = logging.getLogger("ddc.server")

RETENTION_PERIOD_S = 60.0


@dataclass(frozen=True)
class FinishState:
    """What the store records for a finished attempt."""

    status: ApiStatus
    message: str
    error: str | None
    stroke_exceeded: bool
    metrics_json: str | None
    npz: bytes | None


def finish_state(outcome: RunOutcome) -> FinishState:
    """The stored state of ``outcome``: a stroke_exceeded run is failed with its message
    as error (metrics and series kept); see :func:`server.status.from_core_status`."""
    status = from_core_status(outcome.core_status)
    return FinishState(
        status,
        outcome.message,
        outcome.message if status is ApiStatus.FAILED else None,
        outcome.core_status is RunStatus.STROKE_EXCEEDED,
        outcome.metrics_json,
        outcome.npz,
    )


def job_of(run: RunRow, base_json: Callable[[str], str]) -> Job:
    """The worker's job for a claimed run; ``base_json(sweep_id)`` reads a sweep's base."""
    if run.config_json is not None:
        return Job(run.id, run.attempt, config_json=run.config_json)
    return Job(
        run.id, run.attempt, base_json=base_json(run.sweep_id or ""), overrides=run.overrides
    )


class Dispatcher:
    """Keeps ``executor.capacity()`` runs in flight; retries runs whose worker died.

    Parameters
    ----------
    store : Store
    executor : JobExecutor
    max_attempts : int
        Dispatches of one run before a lost worker fails it instead of retrying.
    on_claim : callable, optional
        Called with each claimed run row (the metrics' queue wait).
    on_finish : callable, optional
        Called with (run row as claimed, final status, run seconds) after each stored
        outcome (the metrics' run durations).
    time_limit_s : float, optional
        Wall-clock limit of one attempt, from its dispatch.
    running_cap : callable, optional
        The executor's capacity -> runs one key may run at once (None: no cap).
    retention_s : float
        Delete runs and sweeps finished this long ago (checked every
        ``RETENTION_PERIOD_S``); 0 keeps them.
    clock : callable
        Monotonic seconds (tests inject their own).
    """

    def __init__(
        self,
        store: Store,
        executor: JobExecutor,
        max_attempts: int,
        on_claim: Callable[[RunRow], None] | None = None,
        on_finish: Callable[[RunRow, ApiStatus, float], None] | None = None,
        time_limit_s: float | None = None,
        running_cap: Callable[[int], int | None] | None = None,
        retention_s: float = 0.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.store = store
        self.executor = executor
        self.max_attempts = max_attempts
        self.on_claim = on_claim
        self.on_finish = on_finish
        self.time_limit_s = time_limit_s
        self.running_cap = running_cap
        self.clock = clock
        self.retention_s = retention_s
        self._purged_at = float("-inf")
        self._deadlines: dict[str, float] = {}
        self._timed_out: set[str] = set()
        self._inflight: dict[str, int] = {}
        self._bases: dict[str, str] = {}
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
        """Look at the queue now (after a submit), unless every slot is busy: a finished
        run wakes the loop itself, so a burst of submits does not wake it for nothing."""
        with self._lock:
            busy = len(self._inflight) >= self.executor.capacity()
        if not busy:
            self._wake.set()

    def inflight(self) -> int:
        """Runs handed to the executor and not finished."""
        with self._lock:
            return len(self._inflight)

    def cancel(self, run_id: str) -> None:
        """Tell the executor to stop ``run_id`` if it is in flight here."""
        with self._lock:
            inflight = run_id in self._inflight
        if inflight:
            self.executor.cancel(run_id)

    def _loop(self) -> None:
        while not self._stopping.is_set():
            self._wake.wait(timeout=self._next_wait_s())
            self._wake.clear()
            try:
                self.stop_overdue()
                self._purge_if_due()
                self._fill()
            except Exception:  # keep dispatching whatever one bad moment did
                log.exception("dispatch failed")

    def _next_wait_s(self) -> float:
        with self._lock:
            first = min(self._deadlines.values(), default=None)
        if first is None:
            return 1.0
        return min(1.0, max(0.0, first - self.clock()))

    def _purge_if_due(self) -> None:
        if not self.retention_s or self.clock() - self._purged_at < RETENTION_PERIOD_S:
            return
        self._purged_at = self.clock()
        deleted = self.store.delete_finished_before(time.time() - self.retention_s)
        if deleted:
            log.info("deleted %d runs older than the retention age", deleted)

    def stop_overdue(self) -> list[str]:
        """Stop every run in flight past its wall-clock limit; the ids stopped now."""
        now = self.clock()
        with self._lock:
            overdue = [r for r, t in self._deadlines.items() if t <= now]
            for run_id in overdue:
                del self._deadlines[run_id]
                self._timed_out.add(run_id)
        for run_id in overdue:
            log.warning("run %s passed its limit of %g s; stopping it", run_id, self.time_limit_s)
            self.executor.cancel(run_id)
        return overdue

    def _base_json(self, sweep_id: str) -> str:
        if sweep_id not in self._bases:
            sweep = self.store.get_sweep(sweep_id)
            if len(self._bases) > 64:
                self._bases.clear()
            self._bases[sweep_id] = sweep.base_json if sweep else "{}"
        return self._bases[sweep_id]

    def _fill(self) -> None:
        while not self._stopping.is_set():
            with self._lock:
                if len(self._inflight) >= self.executor.capacity():
                    return
            cap = self.running_cap(self.executor.capacity()) if self.running_cap else None
            run = self.store.claim_next(cap)
            if run is None:
                return
            if self.on_claim is not None:
                self.on_claim(run)
            with self._lock:
                self._inflight[run.id] = run.attempt
                if self.time_limit_s is not None:
                    self._deadlines[run.id] = self.clock() + self.time_limit_s
            try:
                future = self.executor.submit(job_of(run, self._base_json))
            except Exception as exc:
                self._finish_error(run, exc)
                continue
            future.add_done_callback(functools.partial(self._done, run))

    def _done(self, run: RunRow, future: Future) -> None:
        try:
            state = self._timed_out_state(run, finish_state(future.result()))
            self.store.finish_run(
                run.id,
                run.attempt,
                state.status,
                error=state.error,
                message=state.message,
                stroke_exceeded=state.stroke_exceeded,
                metrics_json=state.metrics_json,
                npz=state.npz,
            )
            self._finished(run, state.status)
        except self.executor.lost_errors as exc:
            if self._stopping.is_set():
                pass  # still 'running': queued again at the next start
            elif run.attempt < self.max_attempts or not getattr(exc, "counts_as_attempt", True):
                log.warning(
                    "run %s lost its worker (attempt %d); queued again", run.id, run.attempt
                )
                self.store.requeue_run(run.id, run.attempt, getattr(exc, "refund_attempt", False))
            else:
                self.store.finish_run(
                    run.id,
                    run.attempt,
                    ApiStatus.FAILED,
                    error=(f"worker process died on each of {run.attempt} attempts ({exc})"),
                )
                self._finished(run, ApiStatus.FAILED)
        except BaseException as exc:
            self._finish_error(run, exc)
        finally:
            self._forget(run.id)
            self._wake.set()

    def _timed_out_state(self, run: RunRow, state: FinishState) -> FinishState:
        """A run stopped at its wall-clock limit ends timed_out, with what it computed."""
        if run.id not in self._timed_out or state.status is not ApiStatus.CANCELLED:
            return state
        why = f"stopped at this server's wall-clock limit of {self.time_limit_s:g} s per run"
        return replace(state, status=ApiStatus.TIMED_OUT, message=why, error=why)

    def _forget(self, run_id: str) -> None:
        with self._lock:
            self._inflight.pop(run_id, None)
            self._deadlines.pop(run_id, None)
            self._timed_out.discard(run_id)

    def _finished(self, run: RunRow, status: ApiStatus) -> None:
        if self.on_finish is not None:
            self.on_finish(run, status, time.time() - (run.started_at or time.time()))

    def _finish_error(self, run: RunRow, exc: BaseException) -> None:
        self.store.finish_run(
            run.id, run.attempt, ApiStatus.FAILED, error=f"{type(exc).__name__}: {exc}"
        )
        self._finished(run, ApiStatus.FAILED)
        self._forget(run.id)
        self._wake.set()
