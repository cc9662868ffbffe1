"""A monotonic wall clock readable inside numba kernels, and the same clock from Python.

numba's nopython mode has no ``time`` module, so :func:`monotonic_s` calls libc's
``clock_gettime(CLOCK_MONOTONIC)`` directly, with the platform's id for that clock
(``time.CLOCK_MONOTONIC``); :func:`now_s` reads the very same clock from Python, so a
deadline computed there is one the kernels can test. The symbol is resolved by name, so
kernels that use it stay cacheable. A call costs no system call where the kernel answers
it in user space (Linux's vDSO). POSIX only (Linux, macOS, the BSDs; a 64-bit
``timespec``): elsewhere importing this module raises ``ImportError`` saying so.
:func:`expired` is the one test of a deadline and a stop flag that every loop of the
solver makes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from collections.abc import Callable
from typing import cast

import llvmlite.binding as llvm
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["monotonic_s", "now_s", "expired", "CLOCK_MONOTONIC", "CHECK_WORK"]

try:
    CLOCK_MONOTONIC = time.CLOCK_MONOTONIC  # the platform's id for it (1 on Linux)
except AttributeError:  # no clock_gettime (Windows)
    raise ImportError(
        "the exact MPC solver's clock needs POSIX clock_gettime(CLOCK_MONOTONIC) "
        "(Linux, macOS, BSD); this platform has none"
    ) from None
# Stage evaluations (one sample's prediction and cost, or a bound's per-sample term) after
# which every loop of the solver calls expired(): a few microseconds of work.
CHECK_WORK = 1024

_libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
llvm.add_symbol("clock_gettime", ctypes.cast(_libc.clock_gettime, ctypes.c_void_p).value)


@intrinsic
def _monotonic_s(typingctx):
    """``clock_gettime(CLOCK_MONOTONIC)`` in seconds, as float64 (callable in nopython code
    only; compare with :func:`now_s`)."""

    def codegen(context, builder, signature, args):
        i64, i32 = ir.IntType(64), ir.IntType(32)
        timespec = ir.LiteralStructType([i64, i64])
        fnty = ir.FunctionType(i32, [i32, timespec.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(fn, [ir.Constant(i32, CLOCK_MONOTONIC), ts])
        sec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        f64 = ir.DoubleType()
        return builder.fadd(
            builder.sitofp(sec, f64),
            builder.fmul(builder.sitofp(nsec, f64), ir.Constant(f64, 1e-9)),
        )

    return types.float64(), codegen


# The intrinsic itself (numba needs the object); typed as what nopython code calls.
monotonic_s = cast(Callable[[], float], _monotonic_s)


def now_s() -> float:
    """The kernels' clock (:func:`monotonic_s`) read from Python, in seconds."""
    return time.clock_gettime(CLOCK_MONOTONIC)


@numba.njit(cache=True, nogil=True, inline="always")
def expired(deadline, stop):
    """True once ``stop[0]`` is non-zero or the clock has reached ``deadline`` (a
    :func:`now_s` time; ``inf``: never, and the clock is not read)."""
    return stop[0] != 0 or (deadline < np.inf and monotonic_s() >= deadline)
