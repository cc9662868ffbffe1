"""The FastAPI application: store, executor, dispatcher and metrics wired together.

:func:`create_app` opens the store (one line naming a corrupt file) and starts the
executor (one line for an unreachable Dask scheduler) before anything serves; the
lifespan starts and stops the dispatcher and checkpoints the WAL on a clean stop.
"""

from __future__ import annotations

import functools
import gc
import ipaddress
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

import ddc_core

from .allow import AllowAllMethods
from .auth import legacy_owner_ids, load_keys, server_secret
from .class_store import ClassStore
from .data_lock import DataDirLock
from .dispatcher import Dispatcher
from .docs import add_offline_docs
from .executors import JobExecutor, make_executor
from .frame_headers import NoFraming
from .limits import BodySizeLimit
from .metrics import ServerMetrics
from .quota import StorageQuota
from .roles import roster_of
from .routes import runs_router, studies_router, sweeps_router, system_router, tries_router
from .settings import Settings
from .store import Store
from .streams import RunPoller
from .strict_json import json_safe

__all__ = ["create_app", "is_loopback"]

log = logging.getLogger("ddc.server")


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def create_app(settings: Settings | None = None, executor: JobExecutor | None = None) -> FastAPI:
    """The ASGI app for ``settings`` (default: from the environment).

    Parameters
    ----------
    settings : Settings, optional
    executor : JobExecutor, optional
        Default: the one ``settings.executor`` names (tests pass an in-process one).

    Raises
    ------
    server.store.StoreError, ValueError
        One line each: a corrupt database, an unreachable scheduler, a bad key file, a
        data dir another server holds.
    """
    settings = settings or Settings.from_env()
    store = Store(settings.db_path)
    keys = load_keys(settings.api_keys, server_secret(settings.data_dir))
    if keys is None and not is_loopback(settings.host):
        log.warning(
            "serving on %s without API keys: anyone who can reach it can submit "
            "and read every run; set DDC_API_KEYS",
            settings.host,
        )
    data_lock = DataDirLock(settings.data_dir)
    try:
        executor = executor or make_executor(settings, store)
    except BaseException:
        data_lock.release()
        raise
    metrics = ServerMetrics(store, executor)
    dispatcher = Dispatcher(
        store,
        executor,
        settings.max_attempts,
        on_claim=metrics.dispatched,
        on_finish=metrics.finished,
        time_limit_s=settings.max_run_seconds,
        running_cap=functools.partial(settings.running_cap, keys=len(keys or ())),
        retention_s=settings.retention_days * 86_400.0,
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        renamed = store.rename_owners(legacy_owner_ids(keys or {}))
        if renamed:
            log.warning("moved %d runs and sweeps to keyed owner ids", renamed)
        requeued = store.recover()
        if requeued:
            log.warning("queued again %d runs left running by the last stop", requeued)
        dispatcher.start()
        gc.freeze()  # what start-up made is never garbage: keep it out of every collection
        log.info("ddc API: data in %s, executor %s", settings.data_dir, settings.executor)
        try:
            yield
        finally:
            await poller.close()
            dispatcher.stop()
            executor.shutdown()
            store.checkpoint()
            data_lock.release()

    app = FastAPI(
        title="ddc job API",
        version=ddc_core.__version__,
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
        description="Submit DDC simulations and sweeps, follow them, fetch results. "
        "Request bodies are ddc_core's config models.",
    )
    app.state.settings, app.state.keys = settings, keys
    app.state.store, app.state.executor = store, executor
    app.state.dispatcher, app.state.metrics = dispatcher, metrics
    app.state.quota = StorageQuota(store, settings.storage_quota_bytes)
    app.state.poller = poller = RunPoller(store, settings.max_streams_per_key)
    app.state.roster, app.state.class_store = roster_of(settings.api_keys, keys), ClassStore(store)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(AllowAllMethods, routes_app=app)
    app.add_middleware(NoFraming)
    for router in (runs_router, sweeps_router, studies_router, system_router, tries_router):
        app.include_router(router)
    add_offline_docs(app)
    return app


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    """FastAPI's 422 body, with non-finite inputs as text so that it is valid JSON."""
    errors = exc.errors() if isinstance(exc, RequestValidationError) else []
    return JSONResponse(status_code=422, content={"detail": json_safe(jsonable_encoder(errors))})
