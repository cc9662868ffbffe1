"""An in-process executor whose runs end only when the test says so.

``ControlledExecutor`` stands where the local workers or Dask stand: the dispatcher hands
it jobs and waits on their futures, and the test resolves each future itself
(:meth:`finish`, :meth:`lose`). Waits are on a condition, never on sleeps.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future

from server.executors import JobExecutor
from server.local_workers import WorkerLost
from server.worker import Job, RunOutcome

__all__ = ["ControlledExecutor"]


class ControlledExecutor(JobExecutor):
    """``slots`` runs at a time; each stays in flight until the test resolves it."""

    lost_errors = (WorkerLost,)

    def __init__(self, slots: int = 1):
        self.slots = slots
        self.jobs: list[Job] = []
        self.cancelled: list[str] = []
        self._futures: dict[str, Future] = {}
        self._changed = threading.Condition()

    def capacity(self) -> int:
        return self.slots

    def submit(self, job: Job) -> Future:
        future: Future = Future()
        with self._changed:
            self.jobs.append(job)
            self._futures[job.run_id] = future
            self._changed.notify_all()
        return future

    def cancel(self, run_id: str) -> None:
        with self._changed:
            self.cancelled.append(run_id)
            self._changed.notify_all()

    def shutdown(self) -> None:
        """Nothing runs anywhere: nothing to stop."""

    def wait_jobs(self, count: int, timeout_s: float = 10.0) -> list[Job]:
        """Block until ``count`` jobs were handed over in all; return them in order."""
        with self._changed:
            if not self._changed.wait_for(lambda: len(self.jobs) >= count, timeout_s):
                raise TimeoutError(f"{len(self.jobs)} of {count} jobs dispatched")
            return list(self.jobs)

    def _resolve(self, run_id: str) -> Future:
        with self._changed:
            return self._futures.pop(run_id)

    def finish(self, run_id: str, outcome: RunOutcome) -> None:
        """End the run with ``outcome``."""
        self._resolve(run_id).set_result(outcome)

    def lose(self, run_id: str) -> None:
        """End the run as if its worker process died."""
        self._resolve(run_id).set_exception(WorkerLost("the test killed it"))
