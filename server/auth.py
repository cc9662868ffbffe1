"""API keys: ``DDC_API_KEYS`` names a file of keys; each key sees only its own work.

The file holds one key per line; blank lines and lines starting with ``#`` are skipped.
A key file that others may read is loudly warned about at start. The store keeps a
keyed hash of each key as its owner id (HMAC-SHA256 with the server's secret, a random
file ``server.secret`` in the data dir made on first start), never the key itself, so
an owner id seen in a log or a backup cannot be checked against guessed keys without
the secret. Without a key file every request acts as the single owner ``anonymous``. A key may be
followed by its role and a display name (:mod:`server.roles`).

The bearer scheme is declared with FastAPI's :class:`~fastapi.security.HTTPBearer`, so
the OpenAPI document carries it and ``/docs`` offers "Authorize".
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import secrets
from pathlib import Path
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

__all__ = [
    "load_keys",
    "owner_of",
    "known_owner",
    "server_secret",
    "legacy_owner_ids",
    "ANONYMOUS",
    "SECRET_NAME",
    "UNAUTHORIZED",
]

log = logging.getLogger("ddc.server")

ANONYMOUS = "anonymous"
SECRET_NAME = "server.secret"

bearer = HTTPBearer(auto_error=False, description="An API key from the DDC_API_KEYS file.")

UNAUTHORIZED: dict[int | str, dict[str, str]] = {
    401: {"description": "A key file is set and the request has no or an unknown key."}
}
"""The OpenAPI answer of every route that needs a key."""


def server_secret(folder: Path) -> bytes:
    """The secret of the owner-id hash in ``folder`` (made, 0600, when missing)."""
    path = Path(folder) / SECRET_NAME
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return path.read_bytes()
    with os.fdopen(fd, "wb") as out:
        secret = secrets.token_bytes(32)
        out.write(secret)
    return secret


def _read_keys(path: Path) -> list[str]:
    mode = path.stat().st_mode
    if mode & 0o077:
        log.warning(
            "DDC_API_KEYS: %s can be read by other users (mode %04o): anyone on this "
            "machine can take every key in it; chmod 600 %s",
            path,
            mode & 0o777,
            path,
        )
    from .roles import read_key_file

    keys = [entry.key for entry in read_key_file(path)]
    if not keys:
        raise ValueError(f"DDC_API_KEYS: {path} holds no keys")
    return keys


def load_keys(path: Path | None, secret: bytes) -> dict[str, str] | None:
    """Map each key in ``path`` to its owner id; None when no file is set."""
    if path is None:
        return None
    return {
        k: "key_" + hmac.new(secret, k.encode(), hashlib.sha256).hexdigest()[:16]
        for k in _read_keys(Path(path))
    }


def legacy_owner_ids(keys: dict[str, str]) -> dict[str, str]:
    """Owner id of earlier versions (an unkeyed sha256) -> this version's, per key."""
    return {"key_" + hashlib.sha256(k.encode()).hexdigest()[:16]: o for k, o in keys.items()}


def _owner(keys: dict[str, str] | None, token: str | None) -> str | None:
    if keys is None:
        return ANONYMOUS
    if token is None:
        return None
    for key, owner in keys.items():
        if hmac.compare_digest(key.encode(), token.strip().encode()):
            return owner
    return None


async def known_owner(request: Request) -> str | None:
    """The owner id of the request's key; ``ANONYMOUS`` without a key file; else None."""
    credentials = await bearer(request)
    return _owner(request.app.state.keys, credentials.credentials if credentials else None)


async def owner_of(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
) -> str:
    """The owner id of the request's ``Authorization: Bearer KEY`` (401 without one)."""
    owner = _owner(request.app.state.keys, credentials.credentials if credentials else None)
    if owner is not None:
        return owner
    raise HTTPException(
        401,
        "missing or unknown API key: send 'Authorization: Bearer KEY'",
        headers={"WWW-Authenticate": "Bearer"},
    )
