"""``/v1/system`` (force levels, defaults, limits), ``/v1/health`` and ``/metrics``."""

from __future__ import annotations

import typing

from fastapi import APIRouter, Request
from fastapi.responses import Response

import ddc_core
from ddc_core import ForceLevels, SimulationConfig
from ddc_core.config import ControllerConfig

from ..auth import UNAUTHORIZED, known_owner
from ..deps import OwnerDep, SettingsDep, StoreDep
from ..metrics import own_queue_depth
from ..models import ForceLevelPublic, HealthPublic, LimitsPublic, SystemPublic

__all__ = ["router", "controller_kinds"]

router = APIRouter(tags=["system"])


def controller_kinds() -> list[str]:
    """The ``kind`` of every controller config the core defines."""
    union = typing.get_args(ControllerConfig)[0]
    return [model.model_fields["kind"].default for model in typing.get_args(union)]


@router.get("/v1/system", response_model=SystemPublic, responses=UNAUTHORIZED)
def get_system(settings: SettingsDep, owner: OwnerDep) -> SystemPublic:
    """The default system's force-level table, the default run config and the limits."""
    defaults = SimulationConfig()
    levels = ForceLevels.from_system(defaults.system)
    steady = levels.steady_positions_m()
    limits = LimitsPublic(**{name: getattr(settings, name) for name in LimitsPublic.model_fields})
    return SystemPublic(
        levels=[
            ForceLevelPublic(
                level=i + 1,
                force_n=float(levels.forces_n[i]),
                lines=levels.lines[i].tolist(),
                pressures_pa=levels.pressures_pa[i].tolist(),
                steady_position_m=float(steady[i]),
            )
            for i in range(levels.count)
        ],
        defaults=defaults,
        controller_kinds=controller_kinds(),
        limits=limits,
    )


@router.get("/v1/health", response_model=HealthPublic, response_model_exclude_none=True)
async def get_health(request: Request, store: StoreDep, settings: SettingsDep) -> HealthPublic:
    """Liveness for anyone; version, executor state and queue only with a valid key."""
    if await known_owner(request) is None:
        return HealthPublic(status="ok")
    executor = request.app.state.executor
    counts = store.status_counts()
    return HealthPublic(
        status="ok",
        version=ddc_core.__version__,
        executor=settings.executor,
        executor_state=executor.state(),
        workers=executor.live(),
        queued=counts["queued"],
        running=counts["running"],
    )


@router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}}, **UNAUTHORIZED},
)
def get_metrics(request: Request, owner: OwnerDep) -> Response:
    """Prometheus text format: runs by status, durations, workers (all keys); the queue
    depth of the calling key only."""
    from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

    text = generate_latest(request.app.state.metrics.registry)
    text += own_queue_depth(request.app.state.store, owner)
    return Response(text, media_type=CONTENT_TYPE_LATEST)
