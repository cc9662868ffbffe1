"""The exact solver against SCIP (an independent MIQP formulation) at N = 8-10.

The seeded cold problems below are ones SCIP solves in seconds (it takes 10 s to
minutes on many others; MPC2 with the band is its hardest case, so that one is `slow`).
"""

import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SystemConfig
from ddc_core.mpc import MpcModel
from ddc_core.mpc.cold import cold_problems

pytest.importorskip("pyscipopt")
from ddc_core.mpc.scip import solve_scip  # noqa: E402

pytestmark = pytest.mark.scip


def problems(config, n, seed, count):
    model = MpcModel(SystemConfig(), config.model_copy(update={"horizon_s": 0.1 * n}))
    return cold_problems(model, count, seed=seed)


def assert_same_optimum(problem, time_limit_s):
    exact = problem.solve_exact()
    scip = solve_scip(problem, time_limit_s=time_limit_s)
    assert exact.optimal and not exact.infeasible
    assert scip.optimal, scip.stop_reason
    assert exact.cost <= scip.cost * (1 + 1e-12)  # nothing SCIP finds is better
    assert scip.lower_bound <= exact.cost * (1 + 1e-6)  # SCIP's proof agrees
    assert scip.cost == pytest.approx(exact.cost, rel=1e-6)


@pytest.mark.parametrize("config", [Mpc1Config(w1=1e-5), Mpc1Config(w1=0.0)])
def test_mpc1_exact_and_scip_prove_the_same_optimum(config):
    for problem in problems(config, 8, seed=5, count=2):
        assert_same_optimum(problem, time_limit_s=120.0)


def test_scip_proves_the_band_infeasible_where_exact_does():
    for problem in problems(Mpc2Config(delta_m=3e-3), 8, seed=5, count=2):
        assert problem.solve_exact().infeasible
        assert solve_scip(problem, time_limit_s=60.0).infeasible


@pytest.mark.slow
def test_mpc2_exact_and_scip_prove_the_same_optimum():
    problem = problems(Mpc2Config(delta_m=3e-3), 10, seed=23, count=1)[0]
    assert_same_optimum(problem, time_limit_s=600.0)
