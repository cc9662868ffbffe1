"""What runs inside a worker process: one simulation, with progress out and cancel in.

``run_in_local_worker`` talks to the SQLite file directly (local pool, same machine);
``run_in_dask_worker`` uses Dask's event log for progress and a Dask ``Event`` for
cancellation (a cluster shares no file). Both return the same picklable outcome dict.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable

from ddc_core import SimulationConfig, simulate

__all__ = ["run_in_local_worker", "run_in_dask_worker", "execute", "PROGRESS_TOPIC",
           "cancel_event_name"]

PROGRESS_TOPIC = "ddc-progress"
PROGRESS_PERIOD_S = 0.2
CANCEL_POLL_PERIOD_S = 0.1

_messages = None  # the local pool's queue to the server, set by init_local_worker


def cancel_event_name(run_id: str) -> str:
    """Name of the Dask ``Event`` that asks ``run_id`` to stop."""
    return f"ddc-cancel-{run_id}"


def execute(config_json: str, progress: Callable[[float], None],
            should_stop: Callable[[], bool]) -> dict:
    """Simulate ``config_json``; return status, message, metrics JSON and npz bytes."""
    config = SimulationConfig.model_validate_json(config_json)
    stop = _throttled(should_stop, CANCEL_POLL_PERIOD_S)
    result = simulate(config, progress=progress, should_stop=stop)
    return {"status": result.status, "message": result.message,
            "metrics_json": result.metrics.model_dump_json(), "npz": result.to_npz_bytes()}


def _throttled(check: Callable[[], bool], period_s: float) -> Callable[[], bool]:
    last = [float("-inf")]

    def throttled() -> bool:
        now = time.monotonic()
        if now - last[0] < period_s:
            return False
        last[0] = now
        return check()
    return throttled


def _progress_writer(send: Callable[[float], None]) -> Callable[[float], None]:
    """Send progress at most every PROGRESS_PERIOD_S; the final 1.0 comes with the result."""
    last = [time.monotonic()]

    def write(fraction: float) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_PERIOD_S and fraction < 1.0:
            last[0] = now
            send(fraction)
    return write


def _prepare_local_worker(server_pid: int, niceness: int) -> None:
    """Once per process: yield the CPU to the API, and end when the server is gone."""
    import psutil

    # Simulations are batch work on the API's machine: run them below the API's
    # priority, so that submitting and polling stay quick while every core computes.
    if niceness:
        os.nice(niceness)

    def watch() -> None:
        while True:
            try:
                alive = psutil.Process(server_pid).status() != psutil.STATUS_ZOMBIE
            except psutil.NoSuchProcess:
                alive = False
            if not alive:
                os._exit(1)
            time.sleep(0.5)
    threading.Thread(target=watch, name="ddc-server-watchdog", daemon=True).start()


def init_local_worker(messages, server_pid: int, niceness: int) -> None:
    """Local-pool initializer: keep the server's message queue; see ``_prepare_local_worker``."""
    global _messages
    _messages = messages
    _prepare_local_worker(server_pid, niceness)


def run_in_local_worker(db_path: str, run_id: str, attempt: int, config_json: str) -> dict:
    """Local-pool entry point.

    Progress goes to the server over the pool's queue (the server is the only writer of
    the SQLite file, so its requests never wait on a worker's lock); the cancel flag is
    read from the file (WAL readers take no lock).
    """
    from .store import Store

    store = Store(db_path, create=False)
    _messages.put({"run_id": run_id, "attempt": attempt,
                   "started_on": f"{socket.gethostname()}:{os.getpid()}"})

    def send(fraction: float) -> None:
        _messages.put({"run_id": run_id, "attempt": attempt, "progress": fraction})
    try:
        return execute(config_json, _progress_writer(send), lambda: store.cancel_requested(run_id))
    finally:
        store.close()


def run_in_dask_worker(run_id: str, attempt: int, config_json: str) -> dict:
    """Dask entry point: progress as worker events, cancellation as a Dask ``Event``."""
    from distributed import Event, get_worker

    worker = get_worker()
    worker.log_event(PROGRESS_TOPIC, {"run_id": run_id, "attempt": attempt,
                                      "started_on": worker.address})
    cancel = Event(cancel_event_name(run_id))

    def send(fraction: float) -> None:
        worker.log_event(PROGRESS_TOPIC, {"run_id": run_id, "attempt": attempt,
                                          "progress": fraction})
    return execute(config_json, _progress_writer(send), cancel.is_set)
