"""Server settings (pydantic-settings): flags over ``DDC_*`` variables over defaults."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from ddc_core.config import MAX_DURATION_S
from ddc_core.cost import DEFAULT_BUDGET
from ddc_core.sweeps import MAX_SWEEP_POINTS

__all__ = ["Settings", "DEFAULT_DATA_DIR", "EXECUTOR_SCHEMES"]

DEFAULT_DATA_DIR = Path("ddc-data")
EXECUTOR_SCHEMES = ("dask://", "tcp://", "tls://")


def _default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


class Settings(BaseSettings):
    """Everything the server can be told. Each field ``name`` reads ``DDC_NAME`` too.

    The cost budget (``max_plant_steps`` .. ``max_run_memory_bytes``, and the estimated
    work against ``max_run_work_s``) is checked on every submitted run and sweep point before
    it is stored; see ``server.cost``.
    """

    model_config = SettingsConfigDict(
        env_prefix="DDC_", frozen=True, extra="ignore", env_ignore_empty=True
    )

    host: str = Field("127.0.0.1", description="listen address")
    port: int = Field(8000, ge=0, le=65535, description="API port (0: any free port)")
    data_dir: Path = Field(DEFAULT_DATA_DIR, description="folder of the SQLite store")
    workers: int = Field(
        default_factory=_default_workers,
        ge=1,
        le=256,
        description="local worker processes, one run each",
    )
    executor: str = Field("local", description="'local', 'dask://HOST:PORT' or 'tls://HOST:PORT'")
    api_keys: Path | None = Field(None, description="file with one API key per line")
    allow_keyless: bool = Field(
        False, description="serve a non-loopback address without API keys (else refused)"
    )
    max_queued_per_key: int = Field(5000, ge=1, le=10**7)
    max_body_bytes: int = Field(4 * 1024 * 1024, ge=1024, le=1 << 30)
    max_duration_s: float = Field(MAX_DURATION_S, ge=1e-3, le=MAX_DURATION_S)
    max_sweep_points: int = Field(MAX_SWEEP_POINTS, ge=1, le=MAX_SWEEP_POINTS)
    max_attempts: int = Field(2, ge=1, le=100)
    worker_niceness: int = Field(10, ge=0, le=19)
    dashboard_port: int = Field(8080, ge=0, le=65535)
    max_plant_steps: int = Field(
        int(DEFAULT_BUDGET.max_plant_steps or 0),
        ge=1,
        le=10**12,
        description="plant integration steps of one run",
    )
    max_controller_steps: int = Field(
        int(DEFAULT_BUDGET.max_controller_steps or 0),
        ge=1,
        le=10**12,
        description="controller samples of one run",
    )
    max_run_seconds: float = Field(
        300.0,
        ge=1.0,
        le=86_400.0,
        description="wall-clock limit of one run attempt (then it is stopped: timed_out)",
    )
    max_run_work_s: float = Field(
        DEFAULT_BUDGET.max_work_s or 0.0,
        ge=1e-3,
        le=86_400.0,
        description="estimated CPU seconds of one run (ddc_core.cost); above it: 422",
    )
    storage_quota_bytes: int = Field(
        2 << 30,
        ge=0,
        le=1 << 50,
        description="bytes one key may store (runs, results, sweeps); 0: no quota",
    )
    retention_days: float = Field(
        0.0,
        ge=0,
        le=36_500,
        description="delete finished runs and sweeps this many days old; 0: keep them",
    )
    max_request_line_bytes: int = Field(
        8192, ge=256, le=1 << 20, description="request target (path and query); 414 above"
    )
    max_header_bytes: int = Field(
        16384, ge=1024, le=1 << 22, description="all request headers together; 431 above"
    )
    max_headers: int = Field(100, ge=8, le=10_000, description="request headers; 431 above")
    header_timeout_s: float = Field(
        10.0,
        gt=0,
        le=600,
        description="a request's line and headers must arrive within this; 408 and close",
    )
    body_timeout_s: float = Field(
        30.0,
        gt=0,
        le=3600,
        description="a request's body must arrive within this of its headers; 408 and close",
    )
    max_streams_per_key: int = Field(
        32, ge=1, le=100_000, description="open /events streams one key may hold"
    )
    max_running_per_key: int = Field(
        0,
        ge=0,
        le=10_000,
        description="runs one key may have running at once; 0: with two keys or more, "
        "every worker but one (all of them when there is only one); without, no cap",
    )
    max_trajectory_samples: int = Field(
        50_000, ge=2, le=200_000, description="(t, x) samples of one trajectory"
    )
    max_run_memory_bytes: int = Field(
        int(DEFAULT_BUDGET.max_memory_bytes or 0),
        ge=1 << 20,
        le=1 << 40,
        description="estimated memory of one run's result",
    )
    worker_memory_bytes: int = Field(
        4 << 30, ge=0, le=1 << 44, description="address-space limit of a local worker; 0: none"
    )
    cancel_grace_s: float = Field(
        1.0, gt=0, le=60, description="after a cancel, kill a worker still running"
    )
    dask_connect_timeout_s: float = Field(
        5.0, gt=0, le=300, description="wait for the Dask scheduler at start and per reconnect"
    )

    @field_validator("executor")
    @classmethod
    def _known_executor(cls, value: str) -> str:
        if value != "local" and not value.startswith(EXECUTOR_SCHEMES):
            raise ValueError("must be 'local', 'dask://HOST:PORT' or 'tls://HOST:PORT'")
        return value

    def running_cap(self, capacity: int, keys: int) -> int | None:
        """Runs one key may run at once on an executor holding ``capacity`` runs, with
        ``keys`` API keys configured (None: no cap; a lone owner may use every worker)."""
        if self.max_running_per_key:
            return self.max_running_per_key
        return max(1, capacity - 1) if keys > 1 else None

    @property
    def db_path(self) -> Path:
        """The SQLite file inside ``data_dir``."""
        return Path(self.data_dir) / "ddc.sqlite3"

    @classmethod
    def from_env(cls, **overrides: Any) -> Settings:
        """Defaults, then ``DDC_<FIELD>`` variables, then ``overrides`` that are not None."""
        return cls(**{k: v for k, v in overrides.items() if v is not None})
