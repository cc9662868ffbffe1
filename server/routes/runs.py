"""``/v1/runs``: submit, list, show, stream, time series and cancel single runs.

Submit and cancel are ``async``: each is a few short SQLite statements, and running
them on the event loop saves the thread-pool hop that dominated their latency under
load. Submit, the busiest route, reads the store, settings, dispatcher and quota from
``app.state`` itself: each FastAPI dependency costs a resolution on every request.
Showing one run (its config may be large), listing and time series stay in the pool.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.responses import StreamingResponse

from ..auth import UNAUTHORIZED
from ..cost import check_cost
from ..deps import DispatcherDep, OwnerDep, PollerDep, SettingsDep, StoreDep
from ..limits import SUBMIT_LIMITS
from ..models import RunPublic, RunsPublic, SimulationRequest, TimeseriesPublic
from ..settings import Settings
from ..status import FINAL, ApiStatus
from ..store import RunRow, Store
from ..strict_json import StrictJsonRoute
from ..timeseries import decimated, json_chunks
from ..views import run_response, run_summary

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/runs", tags=["runs"], route_class=StrictJsonRoute, responses=UNAUTHORIZED
)

_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"description": "No such run for this key."}}


def _owned_run(store: Store, run_id: str, owner: str) -> RunRow:
    row = store.get_run(run_id, owner)
    if row is None:
        raise HTTPException(404, f"run {run_id!r} not found")
    return row


@router.post(
    "",
    status_code=202,
    response_model=RunPublic,
    responses={
        409: {"description": "Idempotency-Key reused with a different body."},
        422: {"description": "Invalid, or over this server's cost budget (the field named)."},
        **SUBMIT_LIMITS,
    },
)
async def submit_run(
    config: SimulationRequest,
    request: Request,
    owner: OwnerDep,
    idempotency_key: Annotated[str | None, Header(min_length=1, max_length=200)] = None,
) -> Response:
    """Queue one simulation. The same ``Idempotency-Key`` returns the same run.

    The answer states ``time_limit_s``: an attempt still running after it is stopped and
    ends ``timed_out``."""
    state = request.app.state
    store: Store = state.store
    settings: Settings = state.settings
    check_cost(config, settings, [])
    config_json = config.model_dump_json()
    if idempotency_key is not None:
        existing = store.find_idempotent(owner, idempotency_key)
        if existing is not None:
            return _replay(store, existing, config_json, settings)
    state.quota.check_submit(owner, 1, settings.max_queued_per_key)
    row, created = store.create_run(owner, config_json, idempotency_key)
    if not created:
        return _replay(store, row, config_json, settings)
    state.dispatcher.wake()
    return _accepted(store, row, config_json, settings)


def _accepted(store: Store, row: RunRow, config_json: str, settings: Settings) -> Response:
    return run_response(
        store,
        row,
        config_json,
        202,
        {"Location": f"/v1/runs/{row.id}"},
        settings.max_run_seconds,
    )


def _replay(store: Store, row: RunRow, config_json: str, settings: Settings) -> Response:
    if row.config_json != config_json:
        raise HTTPException(409, "Idempotency-Key was already used with a different body")
    return _accepted(store, row, config_json, settings)


@router.get("", response_model=RunsPublic)
def list_runs(
    store: StoreDep,
    owner: OwnerDep,
    status: ApiStatus | None = None,
    sweep_id: Annotated[str | None, Query(max_length=100)] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    cursor: Annotated[
        str | None, Query(pattern=r"^[0-9]{1,18}$", description="next_cursor of the last page")
    ] = None,
) -> RunsPublic:
    """This key's run summaries, newest first, ``limit`` per page."""
    rows, count = store.list_runs(
        owner,
        status.value if status else None,
        limit + 1,
        int(cursor) if cursor is not None else None,
        sweep_id,
    )
    more = len(rows) > limit
    rows = rows[:limit]
    return RunsPublic(
        data=[run_summary(r) for r in rows],
        count=count,
        next_cursor=str(rows[-1].seq) if more else None,
    )


@router.get("/{run_id}", response_model=RunPublic, responses=_NOT_FOUND)
def get_run(run_id: str, store: StoreDep, settings: SettingsDep, owner: OwnerDep) -> Response:
    """Status, progress, timestamps, error, config and (once finished) metrics of one run."""
    row = _owned_run(store, run_id, owner)
    return run_response(store, row, time_limit_s=settings.max_run_seconds)


@router.delete(
    "/{run_id}",
    response_model=RunPublic,
    responses={
        **_NOT_FOUND,
        204: {"description": "The finished run was deleted with its data."},
        409: {"description": "A finished sweep point: delete its sweep."},
    },
)
def delete_run(
    run_id: str,
    store: StoreDep,
    settings: SettingsDep,
    dispatcher: DispatcherDep,
    owner: OwnerDep,
) -> Response:
    """Cancel an active run (a queued one never starts; a running one stops within about a
    second); delete a finished one with its metrics and time series (204)."""
    row = _owned_run(store, run_id, owner)
    if row.status in FINAL:
        if row.sweep_id is not None:
            raise HTTPException(
                409,
                f"run {run_id!r} is a point of sweep {row.sweep_id!r}: delete the sweep "
                f"(DELETE /v1/sweeps/{row.sweep_id})",
            )
        store.delete_run(run_id)
        return Response(status_code=204)
    row = store.request_cancel(run_id) or row
    dispatcher.cancel(run_id)
    return run_response(store, row, time_limit_s=settings.max_run_seconds)


@router.get(
    "/{run_id}/timeseries",
    responses={
        **_NOT_FOUND,
        409: {"description": "The run has no time series yet."},
        200: {"content": {"text/csv": {}}, "model": TimeseriesPublic},
    },
)
def get_timeseries(
    run_id: str,
    store: StoreDep,
    owner: OwnerDep,
    format: Literal["json", "csv"] = "json",
    every: Annotated[
        int,
        Query(
            ge=1, le=1_000_000, description=("Keep every n-th row (and the last one): decimation.")
        ),
    ] = 1,
) -> StreamingResponse:
    """The run's time series as JSON columns or CSV (units in the column names), streamed."""
    row = _owned_run(store, run_id, owner)
    blob = store.timeseries_npz(run_id)
    if blob is None:
        raise HTTPException(409, f"run {run_id!r} is {row.status} and has no time series")
    series = decimated(blob, every)
    if format == "csv":
        return StreamingResponse(series.iter_csv_rows(), media_type="text/csv")
    return StreamingResponse(json_chunks(series, run_id), media_type="application/json")


@router.get(
    "/{run_id}/events",
    responses={
        **_NOT_FOUND,
        200: {
            "content": {"text/event-stream": {}},
            "description": "progress events, then one state event.",
        },
        429: {"description": "This key holds its limit of open event streams."},
    },
)
async def stream_events(
    run_id: str, store: StoreDep, poller: PollerDep, owner: OwnerDep
) -> StreamingResponse:
    """Server-sent events: ``progress`` while queued or running, then the final ``state``
    (at most ``DDC_MAX_STREAMS_PER_KEY`` open streams per key: 429 above)."""
    _owned_run(store, run_id, owner)
    poller.check(owner)
    return StreamingResponse(
        poller.events(run_id, owner),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache"},
    )
