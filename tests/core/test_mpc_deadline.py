"""A budgeted MPC step meets its deadline by construction: the solver is given the step's
budget less a reserve, and a stop by time returns at once with a valid answer."""

import numpy as np
import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SimulationConfig, SystemConfig
from ddc_core.controllers.mpc import BUDGET_RESERVE_MAX_S, Mpc
from ddc_core.mpc import MpcModel, MpcProblem
from ddc_core.mpc.cold import cold_problems
from ddc_core.simulation import simulate

CONFIGS = [Mpc1Config(), Mpc1Config(w1=1e-5), Mpc2Config(delta_m=1e-3), Mpc2Config(delta_m=3e-3)]


@pytest.mark.parametrize("config", CONFIGS)
def test_a_passed_deadline_stops_on_the_first_node_with_a_valid_answer(config):
    model = MpcModel(SystemConfig(), config.model_copy(update={"horizon_s": 0.4}))
    outside_band = improved = 0
    for problem in cold_problems(model, 12, seed=21):
        brute = problem.brute_force()
        stopped = problem.solve_exact(time_budget_s=0.0)
        assert stopped.nodes == 0 and stopped.stop_reason == "time_budget"
        assert not stopped.optimal
        # The kernel's own cost and violation of the answer (no Python work after a stop).
        cost, violation = problem.evaluate(stopped.levels)
        assert stopped.cost == pytest.approx(cost[0], rel=1e-12)
        assert stopped.violation_m == pytest.approx(violation[0], rel=1e-12, abs=1e-15)
        assert not stopped.infeasible or brute.infeasible  # only a proven infeasibility
        assert stopped.lower_bound <= brute.cost * (1 + 1e-12)
        # The warm start (hold the applied level) or a better hold-tail sequence: less
        # violation, or as little and less cost.
        hold = np.full(4, problem.previous_level)
        hold_cost, hold_violation = problem.evaluate(hold)
        if np.array_equal(stopped.levels, hold):
            outside_band += bool(hold_violation[0] > 0)
        else:
            improved += 1
            assert (violation[0], cost[0]) < (hold_violation[0], hold_cost[0])
    assert improved >= 2
    if config.kind == "mpc2":
        assert outside_band >= 1  # a stop before any sequence met the band was seen


@pytest.mark.parametrize("flag", [0, 1])
def test_a_set_stop_flag_ends_on_the_first_node(flag):
    model = MpcModel(SystemConfig(), Mpc1Config(w1=1e-5, horizon_s=1.0))
    problem = cold_problems(model, 1, seed=22)[0]
    result = problem.solve_exact(stop_flag=np.full(1, flag, dtype=np.int64))
    assert (result.stop_reason == "cancelled") == bool(flag)
    assert (result.nodes == 0) == bool(flag)


def test_a_warm_start_out_of_range_names_the_field():
    model = MpcModel(SystemConfig(), Mpc1Config(horizon_s=0.3))
    problem = MpcProblem(model, 0.0, 0.0, 3, np.zeros(3), np.zeros(3))
    for warm in ([1, 2, 28], [0, 1, 1], [1, 1]):
        with pytest.raises(ValueError, match="warm_start: needs 3 levels in 1..27"):
            problem.solve_exact(warm)


@pytest.mark.parametrize(
    "budget_s, reserve_s", [(0.02, BUDGET_RESERVE_MAX_S), (1e-3, 5e-5), (None, 0.0)]
)
def test_the_solver_gets_the_step_budget_less_the_reserve(monkeypatch, budget_s, reserve_s):
    given = []
    original = MpcProblem.solve_exact

    def spy(self, *args, **kwargs):
        given.append(kwargs.get("time_budget_s"))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(MpcProblem, "solve_exact", spy)
    config = Mpc1Config(w1=1e-5, sample_time_s=0.02, horizon_s=0.2, time_budget_s=budget_s)
    controller = Mpc(config)
    stats = simulate(
        SimulationConfig(controller=config, duration_s=0.4), controller=controller
    ).metrics.controller
    assert controller.budget_reserve_s() == pytest.approx(reserve_s)
    steps = given[1:]  # the first solve is reset()'s load of the kernel
    assert len(steps) == stats["steps"] == 20
    if budget_s is None:
        assert steps == [None] * 20 and stats["budget_overruns"] == 0
    else:  # measured from the step's start, so the problem build is already spent
        assert all(0.0 <= t <= budget_s - reserve_s for t in steps)
        assert 0 <= stats["budget_overruns_descheduled"] <= stats["budget_overruns"]
