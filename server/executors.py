"""Where simulations run: local worker processes or a Dask cluster, behind one interface.

An executor takes a :class:`server.worker.Job` and returns a
``concurrent.futures.Future`` of its :class:`server.worker.RunOutcome`. It never keeps
job state: the SQLite store does. ``lost_errors`` are the exceptions meaning "the run's
worker (or the whole cluster) went away", which the dispatcher answers by queueing the
run again.
"""

from __future__ import annotations

import logging
import threading
from abc import ABC, abstractmethod
from concurrent.futures import CancelledError, Future
from typing import Any

from .store import Store
from .worker import PROGRESS_TOPIC, Job, cancel_event_name, run_in_dask_worker

__all__ = ["JobExecutor", "DaskExecutor", "DaskLost", "make_executor", "dask_address"]

log = logging.getLogger("ddc.server")

MONITOR_PERIOD_S = 1.0
NO_WORKERS_GRACE_S = 5.0


class JobExecutor(ABC):
    """The interface the dispatcher drives."""

    lost_errors: tuple[type[BaseException], ...] = ()
    deaths = 0

    @abstractmethod
    def capacity(self) -> int:
        """How many runs to keep in flight (0: none can run now)."""

    def live(self) -> int:
        """Workers alive now (health shows it); by default the capacity."""
        return self.capacity()

    @abstractmethod
    def submit(self, job: Job) -> Future:
        """Start ``job``; the future resolves to its :class:`RunOutcome`."""

    @abstractmethod
    def cancel(self, run_id: str) -> None:
        """Ask a running ``run_id`` to stop."""

    def state(self) -> str:
        """``ok``, ``no_workers`` or ``disconnected``."""
        return "ok"

    @abstractmethod
    def shutdown(self) -> None:
        """Stop the workers; runs still in flight stay 'running' in the store."""


class DaskLost(RuntimeError):
    """The Dask scheduler or every worker went away while the run was in flight.

    The run is queued again however often this happens: it says nothing about the run.
    """

    counts_as_attempt = False


def dask_address(spec: str) -> str:
    """``dask://HOST:PORT`` -> ``tcp://HOST:PORT``; ``tcp://`` and ``tls://`` as given."""
    return "tcp://" + spec.removeprefix("dask://") if spec.startswith("dask://") else spec


def _tls_configured() -> bool:
    import dask

    return bool(
        dask.config.get("distributed.comm.tls.ca-file", None)
        and dask.config.get("distributed.comm.tls.client.cert", None)
    )


class DaskExecutor(JobExecutor):
    """Runs on a Dask distributed scheduler at ``address`` (``tcp://`` or ``tls://``).

    Progress arrives as worker events on :data:`server.worker.PROGRESS_TOPIC` and is
    written to the store here; cancellation sets a named Dask ``Event``. A monitor
    thread watches the connection: when the scheduler is lost, every run in flight is
    given back (:class:`DaskLost`, queued again) and a new client is made as soon as the
    scheduler answers; with no workers for ``NO_WORKERS_GRACE_S``, runs in flight are
    given back too and nothing is dispatched until a worker joins. A ``tls://`` address
    uses the ``distributed.comm.tls`` settings of the Dask configuration (``Security``).
    """

    lost_errors = (DaskLost,)

    def __init__(self, address: str, store: Store, connect_timeout_s: float = 5.0):
        from distributed.scheduler import KilledWorker

        self._killed_worker = KilledWorker
        self.address = address
        self.store = store
        self.connect_timeout_s = connect_timeout_s
        self._lock = threading.Lock()
        self._inflight: dict[str, Future] = {}
        self._workers = 0
        self._state = "disconnected"
        self._no_workers_since: float | None = None
        self._closed = threading.Event()
        if address.startswith("tls://") and not _tls_configured():
            raise ValueError(
                f"executor: {address} needs Dask's TLS settings (the CA file, "
                f"this client's certificate and key: DASK_DISTRIBUTED__COMM__TLS"
                f"__CA_FILE, __CLIENT__CERT, __CLIENT__KEY); see docs/api.md"
            )
        try:
            self.client = self._connect()
        except Exception as exc:
            raise ValueError(
                f"executor: cannot reach the Dask scheduler at {address} "
                f"({type(exc).__name__}: {exc})"
            ) from None
        self._refresh()
        threading.Thread(target=self._monitor, name="ddc-dask-monitor", daemon=True).start()

    def _connect(self) -> Any:
        from distributed import Client
        from distributed.security import Security

        security = Security() if self.address.startswith("tls://") else None
        client = Client(
            self.address,
            timeout=f"{self.connect_timeout_s}s",
            set_as_default=False,
            security=security,
        )
        client.subscribe_topic(PROGRESS_TOPIC, self._on_event)
        return client

    def _on_event(self, event) -> None:
        _, message = event  # Dask adds a "worker" key to every message
        if "started_on" in message:
            self.store.mark_worker(message["run_id"], message["attempt"], message["started_on"])
        else:
            self.store.set_progress(message["run_id"], message["attempt"], message["progress"])

    def _refresh(self) -> None:
        info = self.client.scheduler_info(n_workers=-1).get("workers", {})
        self._workers = sum(w.get("nthreads", 1) for w in info.values())
        self._state = "ok" if self._workers else "no_workers"

    def _give_back(self, why: str) -> None:
        with self._lock:
            lost, self._inflight = self._inflight, {}
        for key, future in lost.items():
            if not future.done():
                log.warning("run %s given back: %s", key, why)
                future.set_exception(DaskLost(why))

    def _monitor(self) -> None:
        import time

        while not self._closed.wait(MONITOR_PERIOD_S):
            try:
                if self.client.status != "running":
                    raise OSError(f"client {self.client.status}")
                self._refresh()
            except Exception as exc:
                self._state = "disconnected"
                self._give_back(f"lost the Dask scheduler at {self.address} ({exc})")
                self._reconnect()
                continue
            if self._workers == 0:
                self._no_workers_since = self._no_workers_since or time.monotonic()
                if time.monotonic() - self._no_workers_since > NO_WORKERS_GRACE_S:
                    self._give_back("the Dask cluster has no workers")
            else:
                self._no_workers_since = None

    def _reconnect(self) -> None:
        try:
            self.client.close(timeout=2)
        except Exception:  # it is gone already
            pass
        try:
            self.client = self._connect()
            self._refresh()
            log.warning("reconnected to the Dask scheduler at %s", self.address)
        except Exception as exc:
            log.warning("Dask scheduler at %s still unreachable (%s)", self.address, exc)

    def capacity(self) -> int:
        return self._workers if self._state == "ok" else 0

    def state(self) -> str:
        return self._state

    def submit(self, job: Job) -> Future:
        key = f"ddc-{job.run_id}-{job.attempt}"
        future: Future = Future()
        with self._lock:
            self._inflight[key] = future
        dask_future = self.client.submit(run_in_dask_worker, job, pure=False, key=key)

        def transfer(done) -> None:
            with self._lock:
                self._inflight.pop(key, None)
            if future.done():
                return
            try:
                future.set_result(done.result())
            except self._killed_worker as exc:
                future.set_exception(RuntimeError(f"Dask gave up on the run: {exc}"))
            except (CancelledError, OSError) as exc:  # the scheduler forgot it
                self._state = "disconnected"  # dispatch nothing until the monitor looked
                future.set_exception(DaskLost(f"{type(exc).__name__}: {exc}"))
            except BaseException as exc:  # the worker's own error, passed on as is
                future.set_exception(exc)

        dask_future.add_done_callback(transfer)
        return future

    def cancel(self, run_id: str) -> None:
        from distributed import Event

        Event(cancel_event_name(run_id), client=self.client).set()

    def shutdown(self) -> None:
        self._closed.set()
        self.client.close()


def make_executor(settings, store: Store) -> JobExecutor:
    """``local`` gives :class:`server.local_workers.LocalWorkers`; an address a Dask one."""
    if settings.executor == "local":
        from .local_workers import LocalWorkers

        return LocalWorkers(
            store,
            settings.workers,
            settings.worker_niceness,
            settings.worker_memory_bytes,
            settings.cancel_grace_s,
        )
    return DaskExecutor(dask_address(settings.executor), store, settings.dask_connect_timeout_s)
