"""Where simulations run: a local process pool or a Dask cluster, behind one interface.

An executor takes a claimed run row and returns a ``concurrent.futures.Future`` of the
worker's outcome dict (see :func:`server.worker.execute`). It never keeps job state: the
SQLite store does. ``lost_errors`` are the exceptions meaning "the worker process died",
which the dispatcher answers by retrying the run.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
from abc import ABC, abstractmethod
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

from ddc_core.sweeps import local_executor, pool_context

from .store import Store
from .worker import (
    PROGRESS_TOPIC,
    cancel_event_name,
    init_local_worker,
    run_in_dask_worker,
    run_in_local_worker,
)

__all__ = ["JobExecutor", "LocalPoolExecutor", "DaskExecutor", "make_executor"]

log = logging.getLogger("ddc.server")


def record_worker_message(store: Store, message: dict) -> None:
    """Write a worker's message (which worker started, or progress) to the store."""
    if "started_on" in message:
        store.mark_worker(message["run_id"], message["attempt"], message["started_on"])
    else:
        store.set_progress(message["run_id"], message["attempt"], message["progress"])


class JobExecutor(ABC):
    """The interface the dispatcher drives."""

    lost_errors: tuple[type[BaseException], ...] = ()

    @abstractmethod
    def capacity(self) -> int:
        """How many runs to keep in flight."""

    @abstractmethod
    def submit(self, run: dict) -> Future:
        """Start ``run`` (a store row); the future resolves to the outcome dict."""

    @abstractmethod
    def cancel(self, run_id: str) -> None:
        """Ask a running ``run_id`` to stop at its next controller step."""

    def recover(self) -> None:
        """Replace whatever a lost worker broke (default: nothing to do)."""

    @abstractmethod
    def shutdown(self) -> None:
        """Stop the workers; runs still in flight stay 'running' in the store."""


class LocalPoolExecutor(JobExecutor):
    """A forkserver (or spawn) process pool of ``workers`` on this machine.

    Workers send progress over a queue that a thread here writes to the store, so this
    process is the store's only writer; they read the cancel flag from the file. A killed
    worker breaks the pool (and may break its queue); :meth:`recover` starts a fresh pool
    with a fresh queue. One run per worker is in flight, so 'running' means a worker has it.
    """

    lost_errors = (BrokenProcessPool,)

    def __init__(self, store: Store, workers: int, niceness: int = 0):
        self.store = store
        self.workers = workers
        self.niceness = niceness
        self._lock = threading.Lock()
        self._closed = False
        self._start_pool()

    def _start_pool(self) -> None:
        self._messages = pool_context().Queue()
        self._pool = local_executor(self.workers, init_local_worker,
                                    (self._messages, os.getpid(), self.niceness))
        threading.Thread(target=self._drain, args=(self._messages,), name="ddc-progress",
                         daemon=True).start()

    def _drain(self, messages) -> None:
        while not self._closed and messages is self._messages:
            try:
                message = messages.get(timeout=0.5)
            except queue.Empty:
                continue
            except (EOFError, OSError):  # the pool that fed it is gone
                return
            record_worker_message(self.store, message)

    def capacity(self) -> int:
        return self.workers

    def submit(self, run: dict) -> Future:
        args = (str(self.store.path), run["id"], run["attempt"], run["config_json"])
        try:
            return self._pool.submit(run_in_local_worker, *args)
        except BrokenProcessPool:
            self.recover()
            return self._pool.submit(run_in_local_worker, *args)

    def cancel(self, run_id: str) -> None:
        """Nothing to send: the worker polls the store's cancel flag."""

    def recover(self) -> None:
        with self._lock:
            if getattr(self._pool, "_broken", False):
                log.warning("a worker process died; starting a fresh pool")
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._start_pool()

    def shutdown(self) -> None:
        self._closed = True
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()


class DaskExecutor(JobExecutor):
    """Runs on a Dask distributed scheduler at ``address`` (``HOST:PORT``).

    Progress arrives as worker events on :data:`server.worker.PROGRESS_TOPIC` and is
    written to the store here; cancellation sets a named Dask ``Event``. Dask retries a
    task whose worker died; once it gives up (``KilledWorker``) the run fails.
    """

    def __init__(self, address: str, store: Store):
        from distributed import Client
        from distributed.scheduler import KilledWorker

        self.lost_errors = ()
        self._killed_worker = KilledWorker
        self.store = store
        self.client = Client(address, timeout="10s", set_as_default=False)
        self.client.subscribe_topic(PROGRESS_TOPIC, self._on_event)

    def _on_event(self, event) -> None:
        _, message = event  # Dask adds a "worker" key to every message
        record_worker_message(self.store, message)

    def capacity(self) -> int:
        workers = self.client.scheduler_info(n_workers=-1).get("workers", {})
        return max(1, sum(w.get("nthreads", 1) for w in workers.values()))

    def submit(self, run: dict) -> Future:
        dask_future = self.client.submit(run_in_dask_worker, run["id"], run["attempt"],
                                         run["config_json"], pure=False,
                                         key=f"ddc-{run['id']}-{run['attempt']}")
        future: Future = Future()

        def transfer(done) -> None:
            try:
                future.set_result(done.result())
            except self._killed_worker as exc:
                future.set_exception(RuntimeError(f"Dask gave up on the run: {exc}"))
            except BaseException as exc:  # the worker's own error, passed on as is
                future.set_exception(exc)
        dask_future.add_done_callback(transfer)
        return future

    def cancel(self, run_id: str) -> None:
        from distributed import Event

        Event(cancel_event_name(run_id), client=self.client).set()

    def shutdown(self) -> None:
        self.client.close()


def make_executor(spec: str, store: Store, workers: int, niceness: int = 0) -> JobExecutor:
    """``local`` gives a :class:`LocalPoolExecutor`; ``dask://HOST:PORT`` a Dask one."""
    if spec == "local":
        return LocalPoolExecutor(store, workers, niceness)
    return DaskExecutor("tcp://" + spec.removeprefix("dask://"), store)
