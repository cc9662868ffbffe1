"""The local executor: one worker process per slot, each isolated from the others.

Each slot owns a process (forked, with the kernels loaded, from the forkserver of
:func:`ddc_core.sweeps.pool_context`; else spawned) and a thread here that hands it jobs
over a pipe and writes what it reports (which worker started, progress) to the store, so
this process stays the store's only writer. A cancel sets the slot's shared cancel token,
which the worker reads between steps; a run still going ``cancel_grace_s`` later has its
process killed and the slot starts a fresh one. A worker that dies costs only its own
run an attempt (:class:`WorkerLost`); the other slots never notice. A worker found dead
while idle is replaced before the next job is handed to it, and one that dies before it
reported the job started (it died idle, just before) charges that run nothing
(:class:`IdleWorkerLost`: queued again with its attempt given back).
"""

from __future__ import annotations

import logging
import os
import queue
import threading
from concurrent.futures import Future
from typing import Any

from ddc_core.status import RunStatus
from ddc_core.sweeps import pool_context

from .executors import JobExecutor
from .store import Store
from .worker import Job, RunOutcome, local_worker_main

__all__ = ["LocalWorkers", "WorkerLost", "IdleWorkerLost"]

log = logging.getLogger("ddc.server")


class WorkerLost(RuntimeError):
    """The worker process of a run died before it answered."""


class IdleWorkerLost(WorkerLost):
    """The worker process died before it started the run: the run is not charged."""

    counts_as_attempt = False
    refund_attempt = True


class _Slot:
    """One worker process and the thread that feeds it."""

    def __init__(self, owner: LocalWorkers, index: int):
        self.owner = owner
        self.index = index
        self.jobs: queue.Queue[tuple[Job, Future, int] | None] = queue.Queue()
        self.busy: Job | None = None
        self.token = 0
        self.cancel_token = pool_context().RawValue("q", 0)
        self.killed_for_cancel = False
        self.process: Any = None
        self._lock = threading.Lock()
        self._spawned = threading.Event()  # the first spawn is over (or was skipped)
        self.thread = threading.Thread(target=self._serve, name=f"ddc-slot-{index}", daemon=True)

    def _spawn(self) -> None:
        ctx = pool_context()
        parent, child = ctx.Pipe()
        o = self.owner
        process = ctx.Process(
            target=local_worker_main,
            name=f"ddc-worker-{self.index}",
            daemon=True,
            args=(child, self.cancel_token, os.getpid(), o.niceness, o.memory_bytes),
        )
        process.start()
        self.process = process
        child.close()
        self.conn = parent

    def _serve(self) -> None:
        try:
            if self.owner.closed:
                return
            self._spawn()
        finally:
            self._spawned.set()
        while not self.owner.closed:
            item = self.jobs.get()
            if item is None:
                return
            job, future, token = item
            if not self.process.is_alive():
                self._replace_dead_idle()
            started = [False]
            try:
                self.conn.send((job, token))
                outcome: RunOutcome | BaseException = self._follow(job, started)
            except (EOFError, OSError):
                outcome = self._lost(job, started[0])
            with self._lock:
                self.busy = None  # free before the future's callbacks dispatch again
            if isinstance(outcome, BaseException):
                future.set_exception(outcome)
            else:
                future.set_result(outcome)

    def _replace_dead_idle(self) -> None:
        process = self.process
        process.join(timeout=5)
        self.owner.idle_deaths += 1
        log.warning(
            "idle worker %s had died (exit code %s); starting a fresh one",
            process.pid,
            process.exitcode,
        )
        self._spawn()

    def _follow(self, job: Job, started: list[bool]) -> RunOutcome | BaseException:
        store = self.owner.store
        while True:
            kind, value = self.conn.recv()
            if kind == "started":
                started[0] = True
                store.mark_worker(job.run_id, job.attempt, value)
            elif kind == "progress":
                store.set_progress(job.run_id, job.attempt, value)
            elif kind == "done":
                return value
            else:
                return RuntimeError(value)

    def _lost(self, job: Job, started: bool) -> RunOutcome | BaseException:
        process = self.process
        process.join(timeout=5)
        code = process.exitcode
        if self.owner.closed:
            return WorkerLost("the server is stopping")
        if not started and not self.killed_for_cancel:
            self._replace_dead_idle()
            return IdleWorkerLost(f"worker {process.pid} had died before it started the run")
        if self.killed_for_cancel:
            outcome: RunOutcome | BaseException = RunOutcome(
                RunStatus.CANCELLED,
                f"cancelled; the worker did not stop within "
                f"{self.owner.cancel_grace_s:g} s and was restarted",
                None,
                None,
            )
        else:
            self.owner.deaths += 1
            log.warning(
                "worker %s died (exit code %s) running %s; starting a fresh one",
                process.pid,
                code,
                job.run_id,
            )
            outcome = WorkerLost(f"its worker process {process.pid} died (exit code {code})")
        self._spawn()
        return outcome

    def submit(self, job: Job, future: Future) -> None:
        with self._lock:
            self.token += 1
            self.busy = job
            self.killed_for_cancel = False
            self.jobs.put((job, future, self.token))

    def cancel(self, run_id: str) -> bool:
        """Stop ``run_id`` if this slot runs it; kill the process after the grace time."""
        with self._lock:
            if self.busy is None or self.busy.run_id != run_id:
                return False
            token = self.token
        self.cancel_token.value = token
        timer = threading.Timer(self.owner.cancel_grace_s, self._kill_if_still, (token,))
        timer.daemon = True
        timer.start()
        return True

    def _kill_if_still(self, token: int) -> None:
        with self._lock:
            if self.busy is None or self.token != token or self.process is None:
                return
            self.killed_for_cancel = True
            process = self.process
            run_id = self.busy.run_id
        log.warning(
            "run %s did not stop within %g s of its cancel; killing worker %s",
            run_id,
            self.owner.cancel_grace_s,
            process.pid,
        )
        process.kill()

    def stop(self) -> None:
        self.jobs.put(None)
        # A process half started when the server exits leaves its child reading
        # preparation data from a closed pipe (a traceback on stderr): let it finish.
        self._spawned.wait(timeout=30)
        if self.process is not None and self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5)


class LocalWorkers(JobExecutor):
    """``workers`` isolated worker processes on this machine (see the module docstring).

    Parameters
    ----------
    store : Store
    workers : int
        Slots, one run each.
    niceness : int
        Added to each worker's nice value.
    memory_bytes : int
        Address-space limit of each worker (0: none).
    cancel_grace_s : float
        How long a cancelled run may take to stop before its worker is killed.
    """

    lost_errors = (WorkerLost,)

    def __init__(
        self,
        store: Store,
        workers: int,
        niceness: int = 0,
        memory_bytes: int = 0,
        cancel_grace_s: float = 1.0,
    ):
        self.store = store
        self.niceness = niceness
        self.memory_bytes = memory_bytes
        self.cancel_grace_s = cancel_grace_s
        self.closed = False
        self.deaths = 0
        self.idle_deaths = 0
        self._slots = [_Slot(self, i) for i in range(workers)]
        for slot in self._slots:
            slot.thread.start()

    def capacity(self) -> int:
        return len(self._slots)

    def live(self) -> int:
        """Worker processes alive now (a dead idle one is replaced at its next job)."""
        return sum(1 for slot in self._slots if slot.process and slot.process.is_alive())

    def state(self) -> str:
        return "ok"

    def submit(self, job: Job) -> Future:
        future: Future = Future()
        for slot in self._slots:
            if slot.busy is None:
                slot.submit(job, future)
                return future
        raise RuntimeError("every local worker is busy")

    def cancel(self, run_id: str) -> None:
        for slot in self._slots:
            if slot.cancel(run_id):
                return

    def shutdown(self) -> None:
        self.closed = True
        for slot in self._slots:
            slot.stop()
