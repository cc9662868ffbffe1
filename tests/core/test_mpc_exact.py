"""The exact solver against brute force over all K^N sequences, and against DE."""

import numpy as np
import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SystemConfig
from ddc_core.mpc import VIOLATION_TIE_M, MpcModel, MpcProblem

SYSTEM = SystemConfig()
# 4 chambers on 2 lines: 16 levels.
SYSTEM_16 = SystemConfig(
    chamber_areas_m2=[235e-4, 122e-4, 87e-4, 50e-4],
    chamber_directions=[1, -1, -1, 1],
    line_pressures_pa=[20e5, 180e5],
)


def random_problem(model, rng, spread_m):
    """A random state, previous level and reference window around the state."""
    n = model.horizon_steps
    x = rng.uniform(-0.15, 0.15)
    v = rng.uniform(-0.08, 0.08)
    x_ref = x + rng.uniform(-spread_m, spread_m) + np.cumsum(rng.uniform(-0.004, 0.004, n))
    v_ref = rng.uniform(-0.05, 0.05, n)
    prev = int(rng.integers(1, model.level_count + 1))
    return MpcProblem(model, x, v, prev, x_ref, v_ref)


def assert_same_optimum(exact, brute):
    assert exact.optimal and exact.gap == 0.0
    assert exact.violation_m == pytest.approx(brute.violation_m, abs=VIOLATION_TIE_M)
    assert exact.cost == pytest.approx(brute.cost, rel=1e-9)
    assert exact.infeasible == brute.infeasible


def check_against_brute_force(config, system, horizons, cases, spread_m, seed):
    rng = np.random.default_rng(seed)
    infeasible = 0
    for n in horizons:
        model = MpcModel(system, config.model_copy(update={"horizon_s": 0.1 * n}))
        for _ in range(cases):
            problem = random_problem(model, rng, spread_m)
            exact = problem.solve_exact()
            brute = problem.brute_force()
            assert_same_optimum(exact, brute)
            cost, violation = problem.evaluate(exact.levels)
            assert cost[0] == pytest.approx(exact.cost, rel=1e-12)
            assert violation[0] == pytest.approx(exact.violation_m, abs=1e-15)
            infeasible += brute.infeasible
    return infeasible


@pytest.mark.parametrize("config", [Mpc1Config(), Mpc1Config(w1=1e-5), Mpc1Config(w1=1e-3, w2=1e4)])
def test_mpc1_equals_brute_force(config):
    check_against_brute_force(config, SYSTEM, (1, 2, 3, 4), 6, 0.01, seed=1)


@pytest.mark.parametrize("delta_m", [1e-3, 3e-3])
def test_mpc2_equals_brute_force_feasible_and_infeasible(delta_m):
    infeasible = check_against_brute_force(
        Mpc2Config(delta_m=delta_m), SYSTEM, (1, 2, 3, 4), 8, 0.01, seed=2
    )
    assert 0 < infeasible < 32  # both kinds of step were checked


@pytest.mark.parametrize("config", [Mpc1Config(w1=1e-5), Mpc2Config(delta_m=2e-3)])
def test_sixteen_levels_equal_brute_force(config):
    check_against_brute_force(config, SYSTEM_16, (1, 2, 3, 4), 5, 0.01, seed=3)


@pytest.mark.slow
@pytest.mark.parametrize(
    "config, spread_m, infeasible",
    [
        (Mpc1Config(), 0.006, 0),
        (Mpc1Config(w1=1e-5), 0.006, 0),
        (Mpc2Config(delta_m=1e-3), 0.003, 0),
        (Mpc2Config(delta_m=1e-3), 0.03, 1),
    ],
)
def test_horizon_five_sampled_equals_brute_force(config, spread_m, infeasible):
    found = check_against_brute_force(config, SYSTEM, (5,), 1, spread_m, seed=4)
    assert found == infeasible


def test_budget_stops_early_with_a_valid_gap():
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.4, w1=1e-5))
    problem = random_problem(model, np.random.default_rng(5), 0.01)
    brute = problem.brute_force()
    stopped = problem.solve_exact(node_budget=3)
    assert not stopped.optimal and stopped.nodes == 3
    assert stopped.lower_bound <= brute.cost * (1 + 1e-12) <= stopped.cost * (1 + 1e-12)
    assert stopped.gap == pytest.approx((stopped.cost - stopped.lower_bound) / stopped.cost)


def test_budget_before_any_feasible_sequence_reports_the_warm_start():
    model = MpcModel(SYSTEM, Mpc2Config(horizon_s=0.4, delta_m=1e-3))
    # Up 5 mm and back: no level held from any point on meets the 1 mm band.
    problem = MpcProblem(model, 0.0, 0.0, 1, [0.002, 0.005, 0.005, 0.002], np.zeros(4))
    stopped = problem.solve_exact(node_budget=1)
    cost, violation = problem.evaluate(stopped.levels)
    assert not stopped.optimal and not stopped.infeasible and stopped.violation_m > 0
    np.testing.assert_array_equal(stopped.levels, [1, 1, 1, 1])
    assert stopped.cost == pytest.approx(cost[0], rel=1e-12)
    assert stopped.violation_m == pytest.approx(violation[0], rel=1e-12)
    assert not problem.solve_exact().infeasible  # the band can be met


def test_cost_to_go_bounds_prune_without_changing_the_optimum():
    rng = np.random.default_rng(6)
    for config in (Mpc1Config(horizon_s=0.5, w1=1e-5), Mpc2Config(horizon_s=0.5)):
        model = MpcModel(SYSTEM, config)
        for _ in range(3):
            problem = random_problem(model, rng, 0.004)
            bounded = problem.solve_exact()
            plain = problem.solve_exact(cost_to_go_bound=False)
            assert bounded.cost == pytest.approx(plain.cost, rel=1e-9)
            assert bounded.nodes < plain.nodes


def test_warm_start_does_not_change_the_optimum():
    model = MpcModel(SYSTEM, Mpc2Config(horizon_s=0.4, delta_m=2e-3))
    problem = random_problem(model, np.random.default_rng(7), 0.004)
    cold = problem.solve_exact()
    for warm in ([1, 1, 1, 1], [27, 3, 27, 3], cold.levels):
        assert problem.solve_exact(warm_start=warm).cost == pytest.approx(cold.cost, rel=1e-12)


@pytest.mark.parametrize(
    "config", [Mpc1Config(w1=1e-5), Mpc2Config(delta_m=3e-3), Mpc2Config(delta_m=1e-3)]
)
def test_exact_is_never_above_differential_evolution(config):
    rng = np.random.default_rng(8)
    model = MpcModel(SYSTEM, config.model_copy(update={"horizon_s": 0.5}))
    for _ in range(3):
        problem = random_problem(model, rng, 0.008)
        exact = problem.solve_exact()
        de = problem.solve_de(maxiter=20, popsize=10, seed=1)
        assert exact.violation_m <= de.violation_m + VIOLATION_TIE_M
        if de.violation_m <= exact.violation_m + VIOLATION_TIE_M:
            assert exact.cost <= de.cost * (1 + 1e-12)


def test_de_is_deterministic_for_a_seed():
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.3, w1=1e-5))
    problem = random_problem(model, np.random.default_rng(9), 0.01)
    one, two = problem.solve_de(seed=3, maxiter=10), problem.solve_de(seed=3, maxiter=10)
    np.testing.assert_array_equal(one.levels, two.levels)
    assert one.solver == "de" and not one.optimal and one.nodes > 0
