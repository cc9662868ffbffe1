"""Server settings: command-line flags over ``DDC_*`` environment variables over defaults."""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from ddc_core.config import MAX_DURATION_S
from ddc_core.sweeps import MAX_SWEEP_POINTS

__all__ = ["Settings", "DEFAULT_DATA_DIR"]

DEFAULT_DATA_DIR = Path("ddc-data")


@dataclass(frozen=True)
class Settings:
    """Everything the server can be told. Each field ``name`` reads ``DDC_NAME`` too.

    Attributes
    ----------
    host, port : where the API listens.
    data_dir : folder of the SQLite store (created if missing); default ``./ddc-data``.
    workers : simulation processes of the local pool (at least 1).
    executor : ``local`` or ``dask://HOST:PORT`` (a running Dask scheduler).
    api_keys : file with one API key per line (DDC_API_KEYS); unset: no authentication.
    max_queued_per_key : queued plus running runs one key may have before 429.
    max_body_bytes : largest request body accepted (413 above).
    max_duration_s : longest simulated duration of one run (422 above).
    max_sweep_points : most points one sweep may have (422 above).
    max_attempts : tries of a run whose worker process died before it is failed.
    worker_niceness : added to the local workers' nice value (0..19), so that the API
        stays quick while simulations use every core.
    dashboard_port : port of the viser dashboard; 0 disables it.
    """

    host: str = "127.0.0.1"
    port: int = 8000
    data_dir: Path = DEFAULT_DATA_DIR
    workers: int = field(default_factory=lambda: max(1, min(2, os.cpu_count() or 1)))
    executor: str = "local"
    api_keys: Path | None = None
    max_queued_per_key: int = 5000
    max_body_bytes: int = 4 * 1024 * 1024
    max_duration_s: float = MAX_DURATION_S
    max_sweep_points: int = MAX_SWEEP_POINTS
    max_attempts: int = 2
    worker_niceness: int = 10
    dashboard_port: int = 8080

    def __post_init__(self) -> None:
        checks = {"port": (0, 65535), "workers": (1, 256), "max_queued_per_key": (1, 10**7),
                  "max_body_bytes": (1024, 1 << 30), "max_duration_s": (1e-3, MAX_DURATION_S),
                  "max_sweep_points": (1, MAX_SWEEP_POINTS), "max_attempts": (1, 100),
                  "worker_niceness": (0, 19), "dashboard_port": (0, 65535)}
        for name, (low, high) in checks.items():
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"{name}: must be {low}..{high}, got {value}")
        if self.executor != "local" and not self.executor.startswith("dask://"):
            raise ValueError(f"executor: must be 'local' or 'dask://HOST:PORT', "
                             f"got {self.executor!r}")

    @property
    def db_path(self) -> Path:
        """The SQLite file inside ``data_dir``."""
        return Path(self.data_dir) / "ddc.sqlite3"

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None, **overrides) -> Settings:
        """Defaults, then ``DDC_<FIELD>`` variables, then ``overrides`` that are not None."""
        environ = os.environ if environ is None else environ
        values = {}
        for f in fields(cls):
            raw = environ.get(f"DDC_{f.name.upper()}")
            if raw is not None and raw != "":
                values[f.name] = _parse(f.name, raw, f.type)
        base = cls(**values)
        return replace(base, **{k: v for k, v in overrides.items() if v is not None})


def _parse(name: str, raw: str, kind) -> object:
    kind = str(kind)
    try:
        if kind.startswith("int"):
            return int(raw)
        if kind.startswith("float"):
            return float(raw)
    except ValueError:
        raise ValueError(f"DDC_{name.upper()}: not a number: {raw!r}") from None
    if "Path" in kind:
        return Path(raw)
    return raw
