"""``/v1/sweeps``: a grid or list of points over a base config, each point one run.

Every point is validated and priced at submission, against the base validated once
(:class:`server.sweep_points.PointChecker`); the base is stored once and each point's run
keeps only its overrides. ``DELETE`` cancels every point.
"""

from __future__ import annotations

import itertools
import json
import math
from datetime import UTC, datetime
from typing import Any

from fastapi import APIRouter, HTTPException, Response
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from ddc_core.metrics import HEADLINE_METRICS
from ddc_core.sweeps import pareto_front

from ..auth import UNAUTHORIZED
from ..cost import check_cost
from ..deps import DispatcherDep, OwnerDep, QuotaDep, SettingsDep, StoreDep
from ..limits import SUBMIT_LIMITS, limit_error
from ..models import SweepCreate, SweepPoint, SweepPublic
from ..settings import Settings
from ..status import FINAL, ApiStatus
from ..store import Store, SweepRow
from ..strict_json import StrictJsonRoute
from ..sweep_points import PointChecker

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/sweeps", tags=["sweeps"], route_class=StrictJsonRoute, responses=UNAUTHORIZED
)


def _point_overrides(body: SweepCreate, max_points: int) -> list[dict[str, Any]]:
    """Every point's overrides: the grid's combinations in order, or the points."""
    source = "points" if body.points is not None else "grid"
    if body.points is not None:
        overrides = body.points
    else:
        grid = body.grid or {}
        if not grid:
            raise limit_error(
                ["grid"], "grid: give at least one parameter with a list of values", grid, None
            )
        for path, values in grid.items():
            if not values:
                raise limit_error(
                    ["grid", path], f"grid.{path}: needs a non-empty list of values", values, None
                )
        count = math.prod(len(v) for v in grid.values())
        if count > max_points:
            raise limit_error(
                ["grid"],
                f"grid: {count} points, more than this server's limit of {max_points}",
                count,
                max_points,
            )
        overrides = [
            dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())
        ]
    if len(overrides) > max_points:
        raise limit_error(
            [source],
            f"{source}: {len(overrides)} points, more than this server's limit of {max_points}",
            len(overrides),
            max_points,
        )
    return overrides


def _check_point(
    body: SweepCreate, checker: PointChecker, overrides: dict[str, Any], settings: Settings
) -> None:
    """Validate and price one point; its config is dropped again (only overrides are kept,
    so a sweep over a large base never holds every point's config at once)."""
    source = "points" if body.points is not None else "grid"
    try:
        config = checker.config(overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise limit_error(
            [source], f"{source}: point {overrides}: {first['msg']}", first.get("input"), None
        ) from exc
    except (ValueError, TypeError, AttributeError) as exc:
        raise limit_error([source], str(exc), None, None) from exc
    check_cost(config, settings, [source])


@router.post(
    "",
    status_code=202,
    response_model=SweepPublic,
    responses={
        422: {"description": "Invalid, or a point over this server's cost budget."},
        **SUBMIT_LIMITS,
    },
)
def submit_sweep(
    body: SweepCreate,
    store: StoreDep,
    settings: SettingsDep,
    dispatcher: DispatcherDep,
    quota: QuotaDep,
    owner: OwnerDep,
) -> SweepPublic:
    """Queue every point of a sweep as its own run (at most ``max_sweep_points``)."""
    check_cost(body.base, settings, ["base"])
    points = _point_overrides(body, settings.max_sweep_points)
    quota.check_submit(owner, len(points), settings.max_queued_per_key)
    checker = PointChecker(body.base)
    for overrides in points:
        _check_point(body, checker, overrides, settings)
    sweep_id = store.create_sweep(
        owner,
        body.base.model_dump_json(),
        body.grid if body.grid is not None else body.points or [],
        points,
    )
    dispatcher.wake()
    sweep = store.get_sweep(sweep_id)
    assert sweep is not None
    return _sweep_public(store, sweep)


@router.get(
    "/{sweep_id}",
    response_model=SweepPublic,
    responses={404: {"description": "No such sweep for this key."}},
)
def get_sweep(sweep_id: str, store: StoreDep, owner: OwnerDep) -> SweepPublic:
    """Progress, the metrics of every point and the Pareto front of energy vs error."""
    sweep = store.get_sweep(sweep_id, owner)
    if sweep is None:
        raise HTTPException(404, f"sweep {sweep_id!r} not found")
    return _sweep_public(store, sweep)


@router.delete(
    "/{sweep_id}",
    response_model=SweepPublic,
    responses={
        404: {"description": "No such sweep for this key."},
        204: {"description": "Every point had finished: the sweep was deleted with its data."},
    },
)
def delete_sweep(
    sweep_id: str, store: StoreDep, dispatcher: DispatcherDep, owner: OwnerDep
) -> Response:
    """Cancel every active point (queued ones never start, running ones stop within about
    a second); once every point has finished, delete the sweep and its runs' data (204)."""
    sweep = store.get_sweep(sweep_id, owner)
    if sweep is None:
        raise HTTPException(404, f"sweep {sweep_id!r} not found")
    if store.delete_sweep(sweep_id):
        return Response(status_code=204)
    for run_id in store.cancel_sweep(sweep_id):
        dispatcher.cancel(run_id)
    return JSONResponse(jsonable_encoder(_sweep_public(store, sweep)))


def _sweep_public(store: Store, sweep: SweepRow) -> SweepPublic:
    rows = store.sweep_points(sweep.id)
    points, counts = [], {s: 0 for s in ApiStatus}
    for row in rows:
        counts[ApiStatus(row.status)] += 1
        metrics = json.loads(row.metrics_json) if row.metrics_json else {}
        points.append(
            SweepPoint(
                index=row.sweep_index or 0,
                run_id=row.id,
                overrides=row.overrides,
                status=ApiStatus(row.status),
                error=row.error,
                **{k: metrics.get(k) for k in HEADLINE_METRICS},
            )
        )
    done = [
        p
        for p in points
        if p.status is ApiStatus.SUCCEEDED and p.e_used_kj is not None and p.e_mse_mm2 is not None
    ]
    front = pareto_front([(p.e_used_kj or 0.0, p.e_mse_mm2 or 0.0) for p in done])
    finished = sum(counts[s] for s in FINAL)
    return SweepPublic(
        id=sweep.id,
        created_at=datetime.fromtimestamp(sweep.created_at, tz=UTC),
        total=sweep.total,
        finished=finished,
        progress=finished / max(sweep.total, 1),
        counts=counts,
        points=points,
        pareto_front=[done[i].index for i in front],
    )
