"""Anytime mode, cancellation and cold problems of the exact MPC solver."""

import threading
import time

import numpy as np
import pytest
from pydantic import ValidationError

from ddc_core.config import Mpc1Config, Mpc2Config, SimulationConfig, SystemConfig
from ddc_core.controllers.mpc import Mpc
from ddc_core.mpc import MpcModel, MpcProblem
from ddc_core.mpc.cold import cold_problems
from ddc_core.simulation import simulate

SYSTEM = SystemConfig()
# How long a test waits for a thread that must end: generous, so that load cannot fail it.
LIVENESS_S = 120.0


def model_for(config, n):
    return MpcModel(SYSTEM, config.model_copy(update={"horizon_s": round(0.1 * n, 10)}))


@pytest.mark.parametrize("config", [Mpc1Config(w1=1e-5), Mpc1Config(), Mpc2Config(delta_m=3e-3)])
def test_cold_optimum_and_stopped_lower_bound_against_brute_force(config):
    stopped_early = 0
    for seed, problem in enumerate(cold_problems(model_for(config, 4), 12, seed=11)):
        brute = problem.brute_force()
        exact = problem.solve_exact()
        assert exact.optimal and exact.infeasible == brute.infeasible
        assert exact.cost == pytest.approx(brute.cost, rel=1e-9)
        anytime = problem.solve_exact(node_budget=1 + seed % 4)
        if brute.infeasible:
            continue
        stopped_early += not anytime.optimal
        assert anytime.lower_bound <= brute.cost * (1 + 1e-12)
        assert brute.cost <= anytime.cost * (1 + 1e-12) or anytime.violation_m > 0
    assert stopped_early >= 3  # the bound was checked on truly unfinished searches


@pytest.mark.parametrize("config", [Mpc1Config(w1=5e-5), Mpc2Config(delta_m=1e-3)])
def test_time_budget_lower_bound_brackets_the_proven_optimum(config):
    unproven = 0
    for problem in cold_problems(model_for(config, 20), 30, seed=12):
        exact = problem.solve_exact()
        assert exact.optimal and exact.stop_reason is None
        for budget_s in (20e-6, 60e-6):
            anytime = problem.solve_exact(time_budget_s=budget_s)
            if exact.infeasible or anytime.violation_m > exact.violation_m:
                continue
            assert anytime.lower_bound <= exact.cost * (1 + 1e-12)
            assert exact.cost <= anytime.cost * (1 + 1e-12)
            if not anytime.optimal:
                unproven += 1
                assert anytime.stop_reason == "time_budget" and anytime.gap > 0
    assert unproven >= 3


def test_a_stop_flag_set_from_another_thread_ends_a_long_solve():
    # A reference that holds for 14 samples and then jumps 3 cm: without the cost-to-go
    # bounds the partial costs cannot tell the early sequences apart, and the search runs
    # for minutes. The solve runs in its own thread; this one sets the flag once the solve
    # is under way and waits for it to end (a liveness bound, not a speed bound).
    x_ref = np.r_[np.zeros(14), np.full(6, 0.03)]
    problem = MpcProblem(model_for(Mpc1Config(w1=1e-5), 20), 0.0, 0.0, 12, x_ref, np.zeros(20))
    flag = np.zeros(1, dtype=np.int64)
    problem.solve_exact(node_budget=1, stop_flag=flag)  # load the kernel
    results = []
    started = threading.Event()

    def solve() -> None:
        started.set()
        results.append(problem.solve_exact(cost_to_go_bound=False, stop_flag=flag))

    solver = threading.Thread(target=solve, daemon=True)
    solver.start()
    assert started.wait(LIVENESS_S)
    time.sleep(0.2)  # let the kernel enter its search: the flag must stop a running loop
    flag[0] = 1
    solver.join(LIVENESS_S)
    assert not solver.is_alive(), "the solve ignored the stop flag"
    (result,) = results
    assert result.stop_reason == "cancelled" and not result.optimal
    assert result.lower_bound <= problem.solve_exact().cost * (1 + 1e-12)


def test_de_stops_on_the_flag_and_on_its_time_budget():
    problem = cold_problems(model_for(Mpc1Config(w1=1e-5), 6), 1, seed=14)[0]
    full = problem.solve_de(maxiter=30, popsize=10, seed=0)
    flag = np.ones(1, dtype=np.int64)
    cancelled = problem.solve_de(maxiter=30, popsize=10, seed=0, stop_flag=flag)
    timed = problem.solve_de(maxiter=30, popsize=10, seed=0, time_budget_s=0.0)
    assert full.stop_reason is None
    assert cancelled.stop_reason == "cancelled" and timed.stop_reason == "time_budget"
    assert cancelled.nodes < full.nodes and timed.nodes < full.nodes


def test_cold_problems_are_seeded():
    model = model_for(Mpc2Config(), 10)
    one, two = cold_problems(model, 3, seed=4), cold_problems(model, 3, seed=4)
    other = cold_problems(model, 3, seed=5)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.x_ref_m, b.x_ref_m)
        assert (a.previous_level, *a.state) == (b.previous_level, *b.state)
    assert not np.array_equal(one[0].x_ref_m, other[0].x_ref_m)
    assert all(abs(p.state[0]) <= 0.15 and abs(p.state[1]) <= 0.03 for p in one)


@pytest.mark.parametrize("value", [0.0, -1.0, 61.0])
def test_time_budget_out_of_range_names_the_field(value):
    with pytest.raises(ValidationError, match="time_budget_s"):
        Mpc1Config(time_budget_s=value)


def budget_run(time_budget_s, duration_s=4.0):
    config = SimulationConfig.model_validate(
        {
            "controller": {
                "kind": "mpc1",
                "w1": 1e-5,
                "sample_time_s": 0.02,
                "horizon_s": 1.0,
                "time_budget_s": time_budget_s,
            },
            "plant": {"kind": "ideal"},
            "duration_s": duration_s,
        }
    )
    return simulate(config).metrics.controller


def test_controller_reports_proven_share_and_budget_overruns():
    exact = budget_run(None)
    assert exact["proven_optimal_share"] == 1.0 and exact["time_budget_s"] is None
    assert exact["budget_overruns"] == 0 and exact["worst_gap"] == 0.0
    tight = budget_run(30e-6)
    assert tight["time_budget_s"] == 30e-6
    assert tight["unproven_steps"] > 0 and 0 < tight["worst_gap"] <= 1
    assert tight["proven_optimal_share"] == pytest.approx(
        1 - tight["unproven_steps"] / tight["steps"]
    )
    assert tight["step_time_max_s"] >= tight["solve_time_max_s"]


def test_cancelled_controller_returns_at_once_and_clears_on_reset():
    config = Mpc1Config(w1=1e-5, sample_time_s=0.02, horizon_s=1.0)
    controller = Mpc(config)
    controller.cancel()
    result = simulate(SimulationConfig(controller=config, duration_s=1.0), controller=controller)
    stats = result.metrics.controller
    assert not stats["cancelled"] and stats["unproven_steps"] == 0  # reset cleared it
    controller.cancel()
    problem = MpcProblem.from_reference(controller.model, 0.0, 0.05, 0.0, 14, _hold(0.0))
    stopped = problem.solve_exact(stop_flag=controller._stop)
    assert controller.cancelled and stopped.stop_reason == "cancelled"


def _hold(x_m):
    class Hold:
        def sample(self, times):
            return np.full(len(times), x_m), np.zeros(len(times))

    return Hold()
