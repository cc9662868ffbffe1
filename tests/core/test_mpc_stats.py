"""The MPC's run statistics are running aggregates that match the per-step record."""

import numpy as np
import pytest

from ddc_core.config import SimulationConfig
from ddc_core.controllers.mpc import _RunningMedian
from ddc_core.engine import ClosedLoop


@pytest.mark.parametrize("n", [1, 2, 7, 50, 501])
def test_the_running_median_is_numpys_median(n):
    values = np.random.default_rng(n).lognormal(size=n)
    median = _RunningMedian()
    for k, v in enumerate(values, 1):
        median.add(float(v))
        if k in (1, 2, 3, n // 2 + 1, n):
            assert median.value == pytest.approx(float(np.median(values[:k])), rel=0, abs=0)
    assert _RunningMedian().value is None


def test_batch_stats_match_the_per_step_record():
    config = SimulationConfig.model_validate(
        {
            "controller": {"kind": "mpc2", "delta_m": 1e-3, "time_budget_s": 0.1},
            "plant": {"kind": "hydraulic"},
            "trajectory": {"segments": [{"duration_s": 1.0, "target_m": 0.02}]},
        }
    )
    loop = ClosedLoop(config)
    loop.advance(1.0)
    mpc = loop.controller
    stats = mpc.stats()
    times, nodes = mpc.solve_times_s, mpc.nodes_per_step
    assert stats["steps"] == times.size == 10
    assert stats["solve_time_median_s"] == float(np.median(times))
    assert stats["solve_time_max_s"] == float(times.max())
    assert stats["nodes_total"] == int(nodes.sum()) and stats["nodes_max"] == int(nodes.max())
    assert stats["step_time_max_s"] >= stats["solve_time_max_s"]
    assert 0 <= stats["budget_overruns_descheduled"] <= stats["budget_overruns"]
    assert 0 < stats["prediction_error_rms_m"] <= stats["prediction_error_max_m"] < 1e-3
