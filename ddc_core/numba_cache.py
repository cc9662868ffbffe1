"""The one place where the core reads numba's on-disk cache internals.

numba has no public API to ask whether a kernel is in its cache, where that cache lives
or to empty one kernel's entries. The touchpoints, all on a caching dispatcher
(``numba.njit(cache=True)``), are:

* ``dispatcher._cache``: its cache, with ``_cache_path`` (the folder of the cache files)
  and ``flush()`` (empty the kernel's index);
* ``dispatcher._cache._cache_file``: its index, with ``_index_path`` (the ``.nbi`` file)
  and ``_load_index()`` (its entries: none when the file is missing, stale for its source
  file or written by another numba version);
* the layout of the cache folder (``__pycache__`` beside the source, or under
  ``NUMBA_CACHE_DIR`` a folder named after the source's folder and the SHA-1 of its path)
  and of the index files' names (``<module>.<kernel>-<line>.py<XY>.nbi``), which
  :func:`index_present` reads without importing numba.

Where a numba release differs, each function answers as if this module did not exist (no
folder known, "cached", nothing emptied), so numba compiles as it would anyway; and
``tests/core/test_numba_cache.py`` checks every touchpoint against the installed numba,
so that such a release fails a test instead of silently turning off the warm-up and the
stale-cache guard.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = [
    "cache_folder",
    "index_path",
    "is_cached",
    "drop_stale",
    "kernels_of",
    "expected_folder",
    "index_present",
]


def _cache(dispatcher: Any) -> Any:
    return getattr(dispatcher, "_cache", None)


def cache_folder(dispatcher: Any) -> str | None:
    """The folder where numba keeps ``dispatcher``'s compiled kernels (None if unknown)."""
    return getattr(_cache(dispatcher), "_cache_path", None)


def index_path(dispatcher: Any) -> str | None:
    """``dispatcher``'s cache index file (None if unknown; it may not exist yet)."""
    return getattr(getattr(_cache(dispatcher), "_cache_file", None), "_index_path", None)


def is_cached(dispatcher: Any) -> bool:
    """Whether numba's cache holds a valid entry for ``dispatcher`` (True if unknown)."""
    load = getattr(getattr(_cache(dispatcher), "_cache_file", None), "_load_index", None)
    if load is None:  # not a caching dispatcher, or other internals
        return True
    try:
        return bool(load())
    except Exception:  # an unreadable index: numba will compile
        return False


def kernels_of(module: ModuleType) -> list[Any]:
    """The caching numba dispatchers defined in ``module``."""
    return [
        value
        for value in vars(module).values()
        if getattr(getattr(value, "py_func", None), "__module__", None) == module.__name__
        and _cache(value) is not None
    ]


def drop_stale(dispatchers: Iterable[Any], sources: Iterable[ModuleType]) -> None:
    """Empty the cache of ``dispatchers`` when one of ``sources`` is newer than its index.

    numba checks a cached kernel against its own source file only, so a kernel that calls
    (and so compiles in) kernels of other modules would load their old machine code after
    an edit of those modules. ``sources`` are the modules whose kernels ``dispatchers``
    call. A read-only cache is left as it is (numba will not write to it either).
    """
    newest = max(os.path.getmtime(str(module.__file__)) for module in sources)
    for dispatcher in dispatchers:
        index = index_path(dispatcher)
        try:
            if index and os.path.exists(index) and os.path.getmtime(index) < newest:
                _cache(dispatcher).flush()
        except OSError:
            pass


def expected_folder(source: Path) -> Path | None:
    """The folder numba will use for the kernels of the file ``source``, found without
    importing numba; None where numba would fall back to a per-user folder."""
    folder = os.path.dirname(os.path.abspath(source))
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:  # numba's folder for a source folder: its name and the SHA-1 of its path
        digest = hashlib.sha1(folder.encode()).hexdigest()
        return Path(root) / f"{os.path.basename(folder)}_{digest}"
    if os.access(folder, os.W_OK):
        return Path(folder) / "__pycache__"
    return None


def index_present(source: Path, name: str) -> bool | None:
    """Whether a cache index of kernel ``name`` of the file ``source`` is in numba's folder
    for it, found without importing numba; None where that folder is unclear."""
    cache = expected_folder(source)
    if cache is None or (cache.exists() and not os.access(cache, os.W_OK)):
        return None
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return any(cache.glob(f"{source.stem}.{name}-*.{tag}.nbi"))
