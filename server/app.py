"""The FastAPI application: store, executor and dispatcher wired up in the lifespan."""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI

import ddc_core

from .allow import AllowAllMethods
from .auth import load_keys
from .dispatcher import Dispatcher
from .executors import make_executor
from .limits import BodySizeLimit
from .routes import runs_router, sweeps_router, system_router
from .settings import Settings
from .store import Store

__all__ = ["create_app"]

log = logging.getLogger("ddc.server")


def create_app(settings: Settings | None = None) -> FastAPI:
    """The ASGI app for ``settings`` (default: from the environment).

    On start it opens the SQLite store in ``settings.data_dir``, queues again every run
    a crash left running, starts the executor and the dispatcher; on stop it ends them
    (runs still in flight are queued again at the next start).
    """
    settings = settings or Settings.from_env()
    keys = load_keys(settings.api_keys)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = Store(settings.db_path)
        requeued = store.recover()
        if requeued:
            log.warning("queued again %d runs left running by the last stop", requeued)
        executor = make_executor(settings.executor, store, settings.workers,
                                 settings.worker_niceness)
        dispatcher = Dispatcher(store, executor, settings.max_attempts)
        app.state.store, app.state.dispatcher = store, dispatcher
        dispatcher.start()
        log.info("ddc API: data in %s, executor %s", settings.data_dir, settings.executor)
        try:
            yield
        finally:
            dispatcher.stop()
            executor.shutdown()

    app = FastAPI(title="ddc job API", version=ddc_core.__version__, lifespan=lifespan,
                  description="Submit DDC simulations and sweeps, follow them, fetch results. "
                              "Request bodies are ddc_core's config models.")
    app.state.settings = settings
    app.state.keys = keys
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(AllowAllMethods, routes_app=app)
    for router in (runs_router, sweeps_router, system_router):
        app.include_router(router)
    return app
