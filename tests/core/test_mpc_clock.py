"""The solver's kernel clock is the platform's monotonic clock, the one Python reads."""

import time

import numba
import numpy as np

from ddc_core.mpc import clock


@numba.njit
def _kernel_now():
    return clock.monotonic_s()


def test_the_clock_id_is_the_platforms():
    assert clock.CLOCK_MONOTONIC == time.CLOCK_MONOTONIC


def test_the_kernel_reads_the_clock_that_python_reads():
    _kernel_now()  # compile first
    for _ in range(100):
        before = clock.now_s()
        inside = _kernel_now()
        after = clock.now_s()
        assert before <= inside <= after


def test_a_deadline_on_now_s_is_seen_by_the_kernels():
    flag = np.zeros(1, dtype=np.int64)
    assert clock.expired(clock.now_s(), flag)  # a deadline already reached
    assert not clock.expired(clock.now_s() + 3600.0, flag)
    assert not clock.expired(np.inf, flag)
    flag[0] = 1
    assert clock.expired(np.inf, flag)
