"""API keys: ``DDC_API_KEYS`` names a file of keys; each key sees only its own work.

The file holds one key per line; blank lines and lines starting with ``#`` are skipped.
A key may be followed by its role and a display name (:mod:`server.roles`).
The store keeps a short hash of the key as the owner, never the key itself. Without a
key file every request acts as the single owner ``anonymous``.
"""

from __future__ import annotations

import hashlib
import hmac
from pathlib import Path

from fastapi import HTTPException, Request

__all__ = ["load_keys", "owner_of", "known_owner", "ANONYMOUS"]

ANONYMOUS = "anonymous"


def load_keys(path: Path | None) -> dict[str, str] | None:
    """Map each key in ``path`` to its owner id; None when no file is set."""
    if path is None:
        return None
    from .roles import read_key_file

    keys = [entry.key for entry in read_key_file(path)]
    if not keys:
        raise ValueError(f"DDC_API_KEYS: {path} holds no keys")
    return {k: "key_" + hashlib.sha256(k.encode()).hexdigest()[:16] for k in keys}


def known_owner(request: Request) -> str | None:
    """The owner id of the request's key; ``ANONYMOUS`` without a key file; else None."""
    keys: dict[str, str] | None = request.app.state.keys
    if keys is None:
        return ANONYMOUS
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer":
        token = token.strip()
        for key, owner in keys.items():
            if hmac.compare_digest(key.encode(), token.encode()):
                return owner
    return None


async def owner_of(request: Request) -> str:
    """The owner id of the request's ``Authorization: Bearer KEY`` (401 without one)."""
    owner = known_owner(request)
    if owner is not None:
        return owner
    raise HTTPException(
        401,
        "missing or unknown API key: send 'Authorization: Bearer KEY'",
        headers={"WWW-Authenticate": "Bearer"},
    )
