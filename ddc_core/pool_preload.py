"""Imported once by the forkserver of the worker pools, before it forks any worker.

:func:`ddc_core.sweeps.pool_context` names this module as the forkserver's preload, so
every worker of a local sweep pool and of ``ddc serve`` forks with numpy, pydantic, numba
and the cached kernels already loaded, instead of loading them itself (CPU spent on every
start and every restart after a crash or a cancel, which ``benchmarks/workers.py``
measures; the forked workers also share those pages). Kernels that are not cached yet
are left for the workers to compile, as without this module.
"""

import logging

from .warmup import load_cached

try:
    load_cached()
except Exception:  # the forkserver must come up whatever happens: the workers load their own
    logging.getLogger("ddc").exception("preloading the kernels into the worker forkserver failed")
