"""The primal heuristics of the exact solver: each returns the best sequence of its family
(checked against every member, evaluated independently), valued by the search's arithmetic."""

import numpy as np
import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SystemConfig
from ddc_core.mpc import MpcModel
from ddc_core.mpc.cold import cold_problems
from ddc_core.mpc.exact import MODE_ENERGY, MODE_TRACKING
from ddc_core.mpc.primal import hold_tails, two_holds


def _family_best(problem, sequences):
    cost, violation = problem.evaluate(np.array(sequences))
    cost = np.where(violation > 0, np.inf, cost) if problem.model.kind == "mpc2" else cost
    return float(cost.min())


@pytest.mark.parametrize("config", [Mpc1Config(w1=1e-5), Mpc2Config(delta_m=3e-3)])
def test_primal_heuristics_return_the_best_of_their_families(config):
    model = MpcModel(SystemConfig(), config.model_copy(update={"horizon_s": 0.6}))
    mode = MODE_TRACKING if config.kind == "mpc1" else MODE_ENERGY
    n, levels = 6, model.level_count
    finite = 0
    for problem in cold_problems(model, 6, seed=23):
        args = (
            problem.state,
            problem.previous_level - 1,
            problem.x_ref_m,
            problem.v_ref_m_s,
            model.forces_n,
            problem.shift_table_j,
            problem.parameters(),
            model.a,
            model.b,
        )
        warm = np.random.default_rng(0).integers(1, levels + 1, n)
        # Hold tails: the warm start's first j levels, then one level to the end.
        tails = [
            np.r_[warm[:j], np.full(n - j, k)] for j in range(n) for k in range(1, levels + 1)
        ] + [warm]
        best, value = hold_tails(
            mode, args[0], args[1], warm - 1, *args[2:], np.inf, np.zeros(1, dtype=np.int64)
        )
        assert value == pytest.approx(_family_best(problem, tails), rel=1e-12)
        if np.isfinite(value):  # (MPC2: inf when no sequence of the family meets the band)
            assert problem.evaluate(best + 1)[0][0] == pytest.approx(value, rel=1e-12)
        finite += bool(np.isfinite(value))
        # Two holds from no incumbent: level k1 for m samples, then k2 to the end.
        pairs = [
            np.r_[np.full(m, k1), np.full(n - m, k2)]
            for k1 in range(1, levels + 1)
            for k2 in range(1, levels + 1)
            if k2 != k1
            for m in range(1, n)
        ]
        found = np.zeros(n, dtype=np.int64)
        value = two_holds(
            mode, args[0], args[1], found, np.inf, *args[2:], np.inf, np.zeros(1, dtype=np.int64)
        )
        assert value == pytest.approx(_family_best(problem, pairs), rel=1e-12)
        if np.isfinite(value):
            assert problem.evaluate(found + 1)[0][0] == pytest.approx(value, rel=1e-12)
    assert finite >= 2
