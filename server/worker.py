"""What runs inside a worker: one simulation, with progress out and cancel in.

:func:`execute` is shared by both executors. A local worker is a process of its own
(:func:`local_worker_main`, one per slot of ``server.local_workers``): it reads jobs from
a pipe, sends progress and the outcome back, and reads its cancel request from shared
memory. A Dask worker (:func:`run_in_dask_worker`) uses Dask's event log for progress
and a Dask ``Event`` for cancellation (a cluster shares no memory with the API).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ddc_core.status import RunStatus

__all__ = [
    "Job",
    "RunOutcome",
    "execute",
    "local_worker_main",
    "run_in_dask_worker",
    "PROGRESS_TOPIC",
    "cancel_event_name",
]

PROGRESS_TOPIC = "ddc-progress"
PROGRESS_PERIOD_S = 0.2
CANCEL_POLL_PERIOD_S = 0.02


@dataclass(frozen=True)
class Job:
    """One attempt of one run, as a worker needs it.

    ``config_json`` is the whole config, or (sweep points) ``base_json`` with the point's
    ``overrides``: a sweep's base travels and is stored once, not once per point.
    """

    run_id: str
    attempt: int
    config_json: str | None = None
    base_json: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunOutcome:
    """How an attempt ended, from worker to dispatcher to store.

    ``core_status`` is ``simulate()``'s (completed, stroke_exceeded, cancelled); metrics
    and series are None when the run was stopped without a result.
    """

    core_status: RunStatus
    message: str
    metrics_json: str | None
    npz: bytes | None


def _config(job: Job):
    from ddc_core import SimulationConfig
    from ddc_core.sweeps import apply_overrides

    if job.config_json is not None:
        return SimulationConfig.model_validate_json(job.config_json)
    base = SimulationConfig.model_validate_json(job.base_json or "{}")
    return apply_overrides(base, job.overrides)


def execute(
    job: Job, progress: Callable[[float], None], should_stop: Callable[[], bool]
) -> RunOutcome:
    """Simulate ``job``'s config; its outcome with metrics JSON and npz bytes.

    A thread polls ``should_stop`` every ``CANCEL_POLL_PERIOD_S``: the loop sees a stop
    between steps, and an MPC controller's solve in progress is cut short at once
    (``Mpc.cancel``), so a run inside one long solve stops with what it computed, on a
    Dask worker too (which cannot be killed like a local worker process).
    """
    from ddc_core import simulate
    from ddc_core.engine import build_controller

    config = _config(job)
    controller = None if config.controller.kind == "pid" else build_controller(config)
    stopped, done = threading.Event(), threading.Event()
    watcher = threading.Thread(
        target=_watch_stop, args=(should_stop, stopped, done, controller), daemon=True
    )
    watcher.start()
    try:
        result = simulate(
            config, controller, progress=_progress_writer(progress), should_stop=stopped.is_set
        )
    finally:
        done.set()
        watcher.join(timeout=1.0)
    return RunOutcome(
        RunStatus(result.status),
        result.message,
        result.metrics.model_dump_json(),
        result.to_npz_bytes(),
    )


def _watch_stop(
    should_stop: Callable[[], bool],
    stopped: threading.Event,
    done: threading.Event,
    controller: Any,
) -> None:
    """Until ``done``: once ``should_stop()``, set ``stopped`` and cancel the solve."""
    while not done.wait(CANCEL_POLL_PERIOD_S):
        if should_stop():
            stopped.set()
            if controller is not None:
                controller.cancel()
            return


def _progress_writer(send: Callable[[float], None]) -> Callable[[float], None]:
    """Send progress at most every PROGRESS_PERIOD_S; the final 1.0 comes with the result."""
    last = [time.monotonic()]

    def write(fraction: float) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_PERIOD_S and fraction < 1.0:
            last[0] = now
            send(fraction)

    return write


def _watch_server(server_pid: int) -> None:
    """End this process when the server is gone (a SIGKILLed server leaves no orphans)."""
    import psutil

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


def local_worker_main(
    conn, cancel_token, server_pid: int, niceness: int, memory_bytes: int
) -> None:
    """A local worker process: run jobs from ``conn`` one at a time until it closes.

    Parameters
    ----------
    conn : multiprocessing.connection.Connection
        Receives :class:`Job`; sends ``("started", worker)``, ``("progress", fraction)``
        and then ``("done", RunOutcome)`` or ``("error", text)`` for each job.
    cancel_token : multiprocessing.sharedctypes value
        The attempt token to stop (see ``server.local_workers``), read between steps.
    server_pid : int
        The API process; this one ends when it is gone.
    niceness : int
        Added to the nice value: simulations yield the CPU to the API.
    memory_bytes : int
        Address-space limit (``RLIMIT_AS``) of this process; 0 leaves it unlimited.
    """
    import resource

    from ddc_core.stops import ignore_sigint

    ignore_sigint()  # a terminal's Ctrl-C is the server's to handle; it stops this worker
    if niceness:  # first: even a spawned worker's imports must not slow the API
        os.nice(niceness)
    _watch_server(server_pid)
    # Forked from the preloaded forkserver, the core is already here; spawned, it loads
    # now, before the limit applies.
    import ddc_core.simulation  # noqa: F401

    if memory_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    worker = f"{socket.gethostname()}:{os.getpid()}"
    while True:
        try:
            job, token = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(("started", worker))

        def send_progress(fraction: float) -> None:
            conn.send(("progress", fraction))

        def stop_asked(mine: int = token) -> bool:
            return bool(cancel_token.value == mine)

        try:
            conn.send(("done", execute(job, send_progress, stop_asked)))
        except MemoryError:
            conn.send(
                (
                    "error",
                    f"MemoryError: the run needed more than this worker's "
                    f"memory limit of {memory_bytes / 2**20:.0f} MiB",
                )
            )
        except Exception as exc:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


def cancel_event_name(run_id: str) -> str:
    """Name of the Dask ``Event`` that asks ``run_id`` to stop."""
    return f"ddc-cancel-{run_id}"


def run_in_dask_worker(job: Job) -> RunOutcome:
    """Dask entry point: progress as worker events, cancellation as a Dask ``Event``."""
    from distributed import Event, get_client, get_worker

    worker = get_worker()
    worker.log_event(
        PROGRESS_TOPIC, {"run_id": job.run_id, "attempt": job.attempt, "started_on": worker.address}
    )
    # The client is bound here, in the task's thread: the thread that polls the event
    # could not find the worker's client by itself.
    cancel = Event(cancel_event_name(job.run_id), client=get_client())

    def send(fraction: float) -> None:
        worker.log_event(
            PROGRESS_TOPIC, {"run_id": job.run_id, "attempt": job.attempt, "progress": fraction}
        )

    return execute(job, send, cancel.is_set)
