"""The API's own models (requests beyond the core config, and every response).

Request bodies reuse the core's pydantic models (:class:`ddc_core.SimulationConfig`), so
the OpenAPI document publishes exactly what ``simulate`` accepts.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, WrapValidator, model_validator

from ddc_core import Metrics, SimulationConfig

from .status import ApiStatus

__all__ = [
    "SimulationRequest",
    "RunLinks",
    "RunSummary",
    "RunPublic",
    "RunsPublic",
    "SweepCreate",
    "SweepPoint",
    "SweepPublic",
    "ForceLevelPublic",
    "LimitsPublic",
    "SystemPublic",
    "HealthPublic",
    "TimeseriesPublic",
]


def _arithmetic_as_value_error(data, handler):
    # Extreme inputs (5e-324 Hz) can overflow inside the core's cross-field checks; that
    # is bad input, answered 422 like any other, not a server error.
    try:
        return handler(data)
    except ArithmeticError as exc:
        raise ValueError(f"a value is out of the computable range ({exc})") from None


SimulationRequest = Annotated[SimulationConfig, WrapValidator(_arithmetic_as_value_error)]
"""The run request body: :class:`ddc_core.SimulationConfig`."""


class RunLinks(BaseModel):
    """Where to go next for a run."""

    self: str
    events: str
    timeseries: str
    cancel: str


class RunSummary(BaseModel):
    """One run as lists show it: everything but its config."""

    id: str
    status: ApiStatus
    progress: float = Field(ge=0, le=1, description="Finished fraction of the simulated time.")
    created_at: datetime
    started_at: datetime | None = Field(
        description="When a worker started the latest attempt (until then: its dispatch)."
    )
    finished_at: datetime | None
    error: str | None = Field(description="Why the run failed (null unless failed).")
    message: str | None = Field(description="simulate()'s message once finished.")
    stroke_exceeded: bool = Field(description="The run left the stroke (its status is failed).")
    cancel_requested: bool
    attempt: int = Field(description="Dispatches so far; above 1 after a lost worker.")
    worker: str | None = Field(description="host:pid or Dask address of the latest attempt.")
    sweep_id: str | None
    sweep_index: int | None
    metrics: Metrics | None = Field(description="Present once the run has a result.")
    links: RunLinks


class RunPublic(RunSummary):
    """One run as ``GET /v1/runs/{id}`` shows it: with its validated config."""

    config: SimulationConfig
    time_limit_s: float | None = Field(
        None,
        description="This server's wall-clock limit of one attempt (DDC_MAX_RUN_SECONDS): "
        "a run still going then is stopped and ends timed_out.",
    )


class RunsPublic(BaseModel):
    """A page of runs, newest first."""

    data: list[RunSummary] = Field(description="Summaries; the config is on GET /v1/runs/{id}.")
    count: int = Field(description="All runs matching the filters, over every page.")
    next_cursor: str | None = Field(description="Pass as ?cursor= for the next page.")


class TimeseriesPublic(BaseModel):
    """A run's time series, one list per column (units in the column names); streamed."""

    run_id: str
    columns: list[str]
    data: dict[str, list[float]]


class SweepCreate(BaseModel):
    """A sweep: a base config and either a grid (cartesian product) or explicit points.

    Keys are dotted config paths such as ``controller.w4`` or ``plant.kind``. Unknown
    top-level fields are refused (a misspelt ``base`` would silently run the default).
    """

    model_config = ConfigDict(extra="forbid")

    base: SimulationRequest = Field(default_factory=SimulationConfig)
    grid: dict[str, list[Any]] | None = Field(
        None,
        description="path -> values; every combination becomes a point.",
        examples=[{"controller.w4": [0.0, 10.0, 100.0]}],
    )
    points: list[dict[str, Any]] | None = Field(
        None, description="Explicit list of {path: value} overrides, one per point."
    )

    @model_validator(mode="after")
    def _one_source(self) -> SweepCreate:
        if (self.grid is None) == (self.points is None):
            raise ValueError("grid: give exactly one of grid or points")
        if self.points is not None and not self.points:
            raise ValueError("points: needs at least one point")
        return self


class SweepPoint(BaseModel):
    """One point of a sweep, with its headline metrics once finished."""

    index: int
    run_id: str
    overrides: dict[str, Any]
    status: ApiStatus
    error: str | None
    e_mse_mm2: float | None
    e_rms_mm: float | None
    e_max_mm: float | None
    e_used_kj: float | None
    p_used_kw: float | None
    n_shift: int | None


class SweepPublic(BaseModel):
    """A sweep: progress, the metrics table and the Pareto front of energy vs error."""

    id: str
    created_at: datetime
    total: int
    finished: int
    progress: float = Field(ge=0, le=1)
    counts: dict[ApiStatus, int]
    points: list[SweepPoint]
    pareto_front: list[int] = Field(
        description="Indices of succeeded points no other beats in both e_used_kj and "
        "e_mse_mm2, by ascending energy."
    )


class ForceLevelPublic(BaseModel):
    """One of the K valve combinations."""

    level: int
    force_n: float
    lines: list[int] = Field(description="0-based supply line of each chamber.")
    pressures_pa: list[float]
    steady_position_m: float


class LimitsPublic(BaseModel):
    """This server's limits on one request (counts are integers)."""

    max_duration_s: float
    max_sweep_points: int
    max_queued_per_key: int
    max_body_bytes: int
    max_plant_steps: int
    max_controller_steps: int
    max_run_seconds: float
    max_run_work_s: float
    max_running_per_key: int = Field(description="0: every worker but one, with 2+ keys.")
    max_streams_per_key: int
    storage_quota_bytes: int = Field(description="0: no quota.")
    max_trajectory_samples: int
    max_run_memory_bytes: int


class SystemPublic(BaseModel):
    """The default system's force levels, the default run config and the server limits."""

    levels: list[ForceLevelPublic]
    defaults: SimulationConfig
    controller_kinds: list[str]
    limits: LimitsPublic


class HealthPublic(BaseModel):
    """Liveness; with a valid key (or on a server without keys) the detail too."""

    status: Literal["ok"]
    version: str | None = None
    executor: str | None = None
    executor_state: Literal["ok", "no_workers", "disconnected"] | None = Field(
        None, description="ok; no_workers (nothing is dispatched); disconnected."
    )
    workers: int | None = Field(None, description="Live workers: runs the executor can hold now.")
    queued: int | None = Field(None, description="Queued runs, all keys.")
    running: int | None = Field(None, description="Running runs, all keys.")
