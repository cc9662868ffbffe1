"""The exact solver against SCIP (an independent MIQP formulation) at N = 8-10."""

import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SystemConfig
from ddc_core.mpc import MpcModel
from ddc_core.mpc.cold import cold_problems

pytest.importorskip("pyscipopt")
from ddc_core.mpc.scip import solve_scip  # noqa: E402

pytestmark = pytest.mark.scip


@pytest.mark.parametrize("config, n, seed", [
    (Mpc1Config(w1=1e-5), 8, 21), (Mpc1Config(w1=0.0), 8, 22),
    (Mpc2Config(delta_m=3e-3), 10, 23), (Mpc2Config(delta_m=1e-3), 10, 24)])
def test_exact_and_scip_prove_the_same_optimum(config, n, seed):
    model = MpcModel(SystemConfig(), config.model_copy(update={"horizon_s": 0.1 * n}))
    compared = 0
    for problem in cold_problems(model, 3, seed=seed):
        exact = problem.solve_exact()
        scip = solve_scip(problem, time_limit_s=120.0)
        assert exact.optimal
        if exact.infeasible:  # no sequence meets the band: SCIP must prove that too
            assert scip.infeasible
            continue
        assert scip.optimal, scip.stop_reason
        compared += 1
        assert exact.cost <= scip.cost * (1 + 1e-12)  # nothing SCIP finds is better
        assert scip.lower_bound <= exact.cost * (1 + 1e-6)  # SCIP's proof agrees
        assert scip.cost == pytest.approx(exact.cost, rel=1e-6)
    assert compared >= 1
