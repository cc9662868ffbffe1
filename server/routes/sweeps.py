"""``/v1/sweeps``: a grid or list of points over a base config, each point one run.

Every point is validated and priced at submission; the base is stored once and each
point's run keeps only its overrides.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, HTTPException
from pydantic import ValidationError

from ddc_core.sweeps import apply_overrides, expand_grid, pareto_front

from ..cost import check_cost
from ..deps import DispatcherDep, OwnerDep, SettingsDep, StoreDep
from ..limits import check_queue, limit_error
from ..models import SweepCreate, SweepPoint, SweepPublic
from ..status import FINAL, ApiStatus
from ..store import Store, SweepRow
from ..strict_json import StrictJsonRoute
from ..views import timestamp

__all__ = ["router", "HEADLINE_METRICS"]

router = APIRouter(prefix="/v1/sweeps", tags=["sweeps"], route_class=StrictJsonRoute)

HEADLINE_METRICS = ("e_mse_mm2", "e_rms_mm", "e_max_mm", "e_used_kj", "p_used_kw", "n_shift")


def _expand(body: SweepCreate, max_points: int) -> list[tuple[dict, Any]]:
    count = len(body.points) if body.points is not None else _grid_size(body.grid or {})
    source = "points" if body.points is not None else "grid"
    if count > max_points:
        raise limit_error([source], f"{source}: {count} points, more than this server's "
                                    f"limit of {max_points}", count, max_points)
    try:
        if body.grid is not None:
            return expand_grid(body.base, body.grid, max_points)
        return [(ov, apply_overrides(body.base, ov)) for ov in body.points or []]
    except ValidationError as exc:
        first = exc.errors()[0]
        raise limit_error([source], f"{source}: {first['msg']}", first.get("input"),
                          None) from exc
    except (ValueError, TypeError, AttributeError) as exc:
        raise limit_error([source], str(exc), None, None) from exc


def _grid_size(grid: dict) -> int:
    count = 1
    for values in grid.values():
        count *= len(values)
    return count


@router.post("", status_code=202, response_model=SweepPublic, responses={
    422: {"description": "Invalid, or a point over this server's cost budget."},
    429: {"description": "This key has too much queued work; see Retry-After."}})
def submit_sweep(body: SweepCreate, store: StoreDep, settings: SettingsDep,
                 dispatcher: DispatcherDep, owner: OwnerDep) -> SweepPublic:
    """Queue every point of a sweep as its own run (at most ``max_sweep_points``)."""
    source = "points" if body.points is not None else "grid"
    check_cost(body.base, settings, ["base"])
    points = _expand(body, settings.max_sweep_points)
    for _, config in points:
        check_cost(config, settings, [source])
    check_queue(store.count_active(owner), len(points), settings.max_queued_per_key)
    sweep_id = store.create_sweep(owner, body.base.model_dump_json(),
                                  body.grid if body.grid is not None else body.points or [],
                                  [ov for ov, _ in points])
    dispatcher.wake()
    sweep = store.get_sweep(sweep_id)
    assert sweep is not None
    return _sweep_public(store, sweep)


@router.get("/{sweep_id}", response_model=SweepPublic,
            responses={404: {"description": "No such sweep for this key."}})
def get_sweep(sweep_id: str, store: StoreDep, owner: OwnerDep) -> SweepPublic:
    """Progress, the metrics of every point and the Pareto front of energy vs error."""
    sweep = store.get_sweep(sweep_id, owner)
    if sweep is None:
        raise HTTPException(404, f"sweep {sweep_id!r} not found")
    return _sweep_public(store, sweep)


def _sweep_public(store: Store, sweep: SweepRow) -> SweepPublic:
    rows = store.sweep_points(sweep.id)
    points, counts = [], {s: 0 for s in ApiStatus}
    for row in rows:
        counts[ApiStatus(row.status)] += 1
        metrics = json.loads(row.metrics_json) if row.metrics_json else {}
        points.append(SweepPoint(
            index=row.sweep_index or 0, run_id=row.id, overrides=row.overrides,
            status=ApiStatus(row.status), error=row.error,
            **{k: metrics.get(k) for k in HEADLINE_METRICS}))
    done = [p for p in points if p.status is ApiStatus.SUCCEEDED]
    front = pareto_front([(p.e_used_kj, p.e_mse_mm2) for p in done])
    finished = sum(counts[s] for s in FINAL)
    return SweepPublic(id=sweep.id, created_at=timestamp(sweep.created_at),
                       total=sweep.total, finished=finished,
                       progress=finished / max(sweep.total, 1), counts=counts,
                       points=points, pareto_front=[done[i].index for i in front])
