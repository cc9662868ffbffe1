"""``/v1/studies``: a paired Monte Carlo study in one request, expanded here into runs.

The study file's model (:class:`ddc_core.study.StudySpec`) is the body. The server
stores it once (as a sweep whose base is the study's and whose definition is the study),
queues one run per draw and controller (overrides only), prices every run with the
service's cost model and limits, and answers progress and the paired figures (GET) and
cancels what has not finished (DELETE).
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Any

import numpy as np
from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, Field

from ddc_core.config import SimulationConfig
from ddc_core.study.spec import StudySpec
from ddc_core.sweeps import apply_overrides

from ..auth import UNAUTHORIZED
from ..cost import check_cost
from ..deps import DispatcherDep, OwnerDep, QuotaDep, SettingsDep, StoreDep
from ..limits import SUBMIT_LIMITS, limit_error
from ..settings import Settings
from ..status import FINAL, ApiStatus
from ..store import Store, SweepRow
from ..strict_json import StrictJsonRoute

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/studies", tags=["studies"], route_class=StrictJsonRoute, responses=UNAUTHORIZED
)
_FIGURES = ("p_used_kw", "e_mse_mm2", "e_max_mm", "n_shift")


class StudyRunPublic(BaseModel):
    """One run of a study: its draw, controller, status and figures once finished."""

    draw: int
    controller: str
    run_id: str
    status: ApiStatus
    p_used_kw: float | None = None
    e_mse_mm2: float | None = None
    e_max_mm: float | None = None
    n_shift: int | None = None
    unproven_steps: int | None = None


class PairedPublic(BaseModel):
    """A controller against the baseline over the draws where both finished."""

    draws: int
    energy_ratio_p5: float | None
    energy_ratio_p50: float | None
    energy_ratio_p95: float | None
    e_max_diff_mm_p50: float | None
    better_on_both_share: float | None = Field(
        description="Share of draws with less energy and no larger e_mse than the baseline."
    )


class StudyPublic(BaseModel):
    """A study's progress, every run and the paired figures so far."""

    id: str
    created_at: datetime
    name: str
    draws: int
    controllers: list[str]
    baseline: str
    total: int
    finished: int
    progress: float
    counts: dict[ApiStatus, int]
    runs: list[StudyRunPublic]
    paired: dict[str, PairedPublic]


def _priced_runs(spec: StudySpec, settings: Settings) -> list[dict[str, Any]]:
    """Every run's overrides, each validated and priced by the service's cost model.

    The one place this route calls the cost model (``server.cost.check_cost``).
    """
    base = spec.sweep_base()
    check_cost(base, settings, ["base"])
    points = []
    for draw in range(spec.draws):
        for label in spec.controllers:
            overrides = spec.overrides(draw, label)
            config: SimulationConfig = apply_overrides(base, overrides)
            check_cost(config, settings, ["parameters"])
            points.append(overrides)
    return points


@router.post(
    "",
    status_code=202,
    response_model=StudyPublic,
    responses={
        422: {"description": "Invalid, too many runs, or a run over the cost budget."},
        **SUBMIT_LIMITS,
    },
)
def submit_study(
    body: StudySpec,
    store: StoreDep,
    settings: SettingsDep,
    dispatcher: DispatcherDep,
    quota: QuotaDep,
    owner: OwnerDep,
) -> StudyPublic:
    """Queue every draw x controller of a study (at most ``max_sweep_points`` runs)."""
    if body.run_count > settings.max_sweep_points:
        raise limit_error(
            ["draws"],
            f"draws: {body.draws} draws x {len(body.controllers)} controllers = "
            f"{body.run_count} runs, more than this server's limit of "
            f"{settings.max_sweep_points}",
            body.run_count,
            settings.max_sweep_points,
        )
    quota.check_submit(owner, body.run_count, settings.max_queued_per_key)
    points = _priced_runs(body, settings)
    study_id = store.create_sweep(
        owner,
        body.sweep_base().model_dump_json(),
        {"study": body.model_dump(mode="json")},
        points,
    )
    dispatcher.wake()
    return _public(store, _owned(store, study_id, owner))


@router.get("/{study_id}", response_model=StudyPublic, responses={404: {"description": "None."}})
def get_study(study_id: str, store: StoreDep, owner: OwnerDep) -> StudyPublic:
    """Progress, every run's figures and the paired comparison so far."""
    return _public(store, _owned(store, study_id, owner))


@router.delete("/{study_id}", response_model=StudyPublic, responses={404: {"description": "None."}})
def cancel_study(
    study_id: str, store: StoreDep, dispatcher: DispatcherDep, owner: OwnerDep
) -> StudyPublic:
    """Cancel every run not yet finished (queued ones never start); finished ones stay."""
    sweep = _owned(store, study_id, owner)
    for row in store.sweep_points(sweep.id):
        if row.status not in FINAL:
            store.request_cancel(row.id)
            dispatcher.cancel(row.id)
    return _public(store, sweep)


def _owned(store: Store, study_id: str, owner: str) -> SweepRow:
    sweep = store.get_sweep(study_id, owner)
    if sweep is None or "study" not in json.loads(sweep.grid_json or "{}"):
        raise HTTPException(404, f"study {study_id!r} not found")
    return sweep


def _public(store: Store, sweep: SweepRow) -> StudyPublic:
    spec = StudySpec.model_validate(json.loads(sweep.grid_json)["study"])
    labels = list(spec.controllers)
    runs, counts = [], {s: 0 for s in ApiStatus}
    figures = {c: {f: np.full(spec.draws, np.nan) for f in _FIGURES} for c in labels}
    for row in store.sweep_points(sweep.id):
        draw, k = divmod(row.sweep_index or 0, len(labels))
        status = ApiStatus(row.status)
        counts[status] += 1
        metrics = json.loads(row.metrics_json) if row.metrics_json else {}
        values = {f: metrics.get(f) for f in _FIGURES}
        if status is ApiStatus.SUCCEEDED:
            for f in _FIGURES:
                figures[labels[k]][f][draw] = values[f]
        unproven = metrics.get("controller", {}).get("unproven_steps", 0) if metrics else None
        runs.append(
            StudyRunPublic(
                draw=draw,
                controller=labels[k],
                run_id=row.id,
                status=status,
                unproven_steps=unproven,
                **values,
            )
        )
    finished = sum(counts[s] for s in FINAL)
    return StudyPublic(
        id=sweep.id,
        created_at=datetime.fromtimestamp(sweep.created_at, tz=UTC),
        name=spec.name,
        draws=spec.draws,
        controllers=labels,
        baseline=spec.baseline,
        total=sweep.total,
        finished=finished,
        progress=finished / max(sweep.total, 1),
        counts=counts,
        runs=runs,
        paired={
            c: _paired(figures[spec.baseline], figures[c]) for c in labels if c != spec.baseline
        },
    )


def _paired(base: dict[str, np.ndarray], other: dict[str, np.ndarray]) -> PairedPublic:
    both = np.isfinite(base["p_used_kw"]) & np.isfinite(other["p_used_kw"])
    if not both.any():
        return PairedPublic(
            draws=0,
            energy_ratio_p5=None,
            energy_ratio_p50=None,
            energy_ratio_p95=None,
            e_max_diff_mm_p50=None,
            better_on_both_share=None,
        )
    ratio = base["p_used_kw"][both] / other["p_used_kw"][both]
    diff = other["e_max_mm"][both] - base["e_max_mm"][both]
    better = (other["p_used_kw"][both] < base["p_used_kw"][both]) & (
        other["e_mse_mm2"][both] <= base["e_mse_mm2"][both]
    )
    p5, p50, p95 = (float(v) for v in np.percentile(ratio, [5, 50, 95]))
    return PairedPublic(
        draws=int(both.sum()),
        energy_ratio_p5=p5,
        energy_ratio_p50=p50,
        energy_ratio_p95=p95,
        e_max_diff_mm_p50=float(np.median(diff)),
        better_on_both_share=float(np.mean(better)),
    )
