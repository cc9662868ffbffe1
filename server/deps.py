"""FastAPI dependencies as ``Annotated`` aliases: store, settings, dispatcher, owner, quota.

They are ``async`` because they only read ``app.state``: FastAPI would run a plain
function in its thread pool, a hop per dependency per request.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .auth import owner_of
from .dispatcher import Dispatcher
from .quota import StorageQuota
from .settings import Settings
from .store import Store
from .streams import RunPoller

__all__ = ["StoreDep", "SettingsDep", "DispatcherDep", "OwnerDep", "QuotaDep", "PollerDep"]


async def _store(request: Request) -> Store:
    return request.app.state.store


async def _settings(request: Request) -> Settings:
    return request.app.state.settings


async def _dispatcher(request: Request) -> Dispatcher:
    return request.app.state.dispatcher


async def _quota(request: Request) -> StorageQuota:
    return request.app.state.quota


async def _poller(request: Request) -> RunPoller:
    return request.app.state.poller


StoreDep = Annotated[Store, Depends(_store)]
PollerDep = Annotated[RunPoller, Depends(_poller)]
QuotaDep = Annotated[StorageQuota, Depends(_quota)]
SettingsDep = Annotated[Settings, Depends(_settings)]
DispatcherDep = Annotated[Dispatcher, Depends(_dispatcher)]
OwnerDep = Annotated[str, Depends(owner_of)]
