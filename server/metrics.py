"""``/metrics`` in the Prometheus text format (prometheus-client), one registry per app.

Counts (runs by status over all keys, executor state and capacity) are read from the
store and the executor at each scrape; durations and worker deaths are recorded as runs
finish. Per-key detail is the caller's own only (:func:`own_queue_depth`): one key never
sees another's owner id or queue.
"""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Histogram
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from .executors import JobExecutor
from .status import ApiStatus
from .store import RunRow, Store

__all__ = ["ServerMetrics", "own_queue_depth"]

_RUN_BUCKETS = (0.1, 0.5, 1, 2, 5, 10, 30, 60, 120, 300, 600, 1800)
_WAIT_BUCKETS = (0.01, 0.05, 0.1, 0.5, 1, 2, 3, 5, 10, 30, 60, 300, 3600)
_STATES = ("ok", "no_workers", "disconnected")


class ServerMetrics:
    """The app's registry: collectors over ``store`` and ``executor`` plus histograms."""

    def __init__(self, store: Store, executor: JobExecutor):
        self.registry = CollectorRegistry()
        self.store, self.executor = store, executor
        self.run_seconds = Histogram(
            "ddc_run_duration_seconds",
            "Wall time of finished runs, by final status",
            ["status"],
            buckets=_RUN_BUCKETS,
            registry=self.registry,
        )
        self.wait_seconds = Histogram(
            "ddc_queue_wait_seconds",
            "Time from submission to dispatch of each attempt",
            buckets=_WAIT_BUCKETS,
            registry=self.registry,
        )
        self.registry.register(self)

    def dispatched(self, run: RunRow) -> None:
        """Record the queue wait of a claimed run."""
        if run.started_at is not None:
            self.wait_seconds.observe(max(0.0, run.started_at - run.created_at))

    def finished(self, run: RunRow, status: ApiStatus, seconds: float) -> None:
        """Record a finished run's duration."""
        self.run_seconds.labels(status.value).observe(max(0.0, seconds))

    def collect(self):
        """The gauges read at scrape time (the prometheus-client collector protocol)."""
        by_status = GaugeMetricFamily("ddc_runs", "Runs in the store, by status", labels=["status"])
        for status, count in self.store.status_counts().items():
            by_status.add_metric([status], count)
        yield by_status
        state = GaugeMetricFamily(
            "ddc_executor_state", "1 for the executor's current state", labels=["state"]
        )
        now = self.executor.state()
        for name in _STATES:
            state.add_metric([name], 1.0 if name == now else 0.0)
        yield state
        yield GaugeMetricFamily(
            "ddc_executor_capacity",
            "Runs the executor can hold now",
            value=self.executor.capacity(),
        )
        yield CounterMetricFamily(
            "ddc_worker_deaths",
            "Local worker processes that died while running a run",
            value=self.executor.deaths,
        )


def own_queue_depth(store: Store, owner: str) -> bytes:
    """The ``ddc_queue_depth{owner}`` gauge of ``owner`` alone, in the text format."""
    from prometheus_client import generate_latest

    registry = CollectorRegistry()

    class _Own:
        def collect(self):
            gauge = GaugeMetricFamily(
                "ddc_queue_depth", "Queued runs of the calling API key", labels=["owner"]
            )
            gauge.add_metric([owner], store.queued_by_owner().get(owner, 0))
            yield gauge

    registry.register(_Own())
    return generate_latest(registry)
