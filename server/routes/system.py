"""``/v1/system`` (force levels, defaults, limits) and ``/v1/health``."""

from __future__ import annotations

import typing

from fastapi import APIRouter

import ddc_core
from ddc_core import ForceLevels, SimulationConfig
from ddc_core.config import ControllerConfig

from ..deps import OwnerDep, SettingsDep, StoreDep
from ..models import ForceLevelPublic, HealthPublic, SystemPublic

__all__ = ["router", "controller_kinds"]

router = APIRouter(prefix="/v1", tags=["system"])


def controller_kinds() -> list[str]:
    """The ``kind`` of every controller config the core defines."""
    union = typing.get_args(ControllerConfig)[0]
    return [model.model_fields["kind"].default for model in typing.get_args(union)]


@router.get("/system", response_model=SystemPublic)
def get_system(settings: SettingsDep, owner: OwnerDep) -> SystemPublic:
    """The default system's force-level table, the default run config and the limits."""
    defaults = SimulationConfig()
    levels = ForceLevels.from_system(defaults.system)
    steady = levels.steady_positions_m()
    return SystemPublic(
        levels=[ForceLevelPublic(level=i + 1, force_n=float(levels.forces_n[i]),
                                 lines=levels.lines[i].tolist(),
                                 pressures_pa=levels.pressures_pa[i].tolist(),
                                 steady_position_m=float(steady[i]))
                for i in range(levels.count)],
        defaults=defaults, controller_kinds=controller_kinds(),
        limits={"max_duration_s": settings.max_duration_s,
                "max_sweep_points": settings.max_sweep_points,
                "max_queued_per_key": settings.max_queued_per_key,
                "max_body_bytes": settings.max_body_bytes})


@router.get("/health", response_model=HealthPublic)
def get_health(store: StoreDep, settings: SettingsDep) -> HealthPublic:
    """Liveness (no key needed) with the queue length."""
    queued, running = store.status_counts()
    return HealthPublic(status="ok", version=ddc_core.__version__, executor=settings.executor,
                        queued=queued, running=running)
