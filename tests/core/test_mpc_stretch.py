"""The work done after a deadline is bounded by construction: every loop of the exact
solver looks at the deadline and the stop flag after at most ``CHECK_WORK`` stage
evaluations, and one that sees them stops at once with a valid answer and an admissible
lower bound. Checked through the stop flag (no wall time is measured)."""

import gc

import numpy as np
import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SimulationConfig, SystemConfig
from ddc_core.controllers.mpc import Mpc
from ddc_core.mpc import MpcModel, MpcProblem
from ddc_core.mpc.bounds import hold_or_two_shifts, prepare_tracking
from ddc_core.mpc.clock import CHECK_WORK
from ddc_core.mpc.cold import cold_problems
from ddc_core.mpc.exact import MODE_ENERGY, MODE_TRACKING
from ddc_core.mpc.primal import hold_tails, path_value, two_holds
from ddc_core.simulation import simulate

SYSTEM = SystemConfig()
GO, STOP = np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64)


def n50_problems(config, count, seed):
    """Cold problems at the real-time horizon: N = 50, T_s = 0.02 s."""
    model = MpcModel(SYSTEM, config.model_copy(update={"sample_time_s": 0.02, "horizon_s": 1.0}))
    return model, cold_problems(model, count, seed=seed)


def kernel_args(problem):
    m = problem.model
    return (
        problem.x_ref_m,
        problem.v_ref_m_s,
        m.forces_n,
        problem.shift_table_j,
        problem.parameters(),
        m.a,
        m.b,
    )


@pytest.mark.parametrize("config", [Mpc1Config(), Mpc2Config(delta_m=3e-3)])
def test_hold_tails_at_a_stop_request_keeps_only_the_first_pass(config):
    model, problems = n50_problems(config, 6, seed=31)
    mode = MODE_TRACKING if config.kind == "mpc1" else MODE_ENERGY
    shorter = 0
    for problem in problems:
        s0, prev, args = problem.state, problem.previous_level - 1, kernel_args(problem)
        # A good sequence with its last samples spoilt: only a late tail can repair it.
        warm = problem.solve_exact(node_budget=200).levels - 1
        warm[45:] = (warm[44] + 13) % model.level_count
        full, full_value = hold_tails(mode, s0, prev, warm, *args, np.inf, GO)
        stopped, value = hold_tails(mode, s0, prev, warm, *args, np.inf, STOP)
        # The warm start or one level held from the start (j = 0), whichever is best.
        family = [warm] + [np.full(50, k) for k in range(model.level_count)]
        values = [path_value(mode, s0, prev, seq, *args) for seq in family]
        assert value == min(values) >= full_value
        assert path_value(mode, s0, prev, stopped, *args) == value
        shorter += value > full_value
    assert shorter >= 1  # the later passes were really cut


@pytest.mark.parametrize("config", [Mpc1Config(w1=1e-5), Mpc2Config(delta_m=1e-3)])
def test_two_holds_at_a_stop_request_changes_nothing(config):
    _, problems = n50_problems(config, 3, seed=32)
    mode = MODE_TRACKING if config.kind == "mpc1" else MODE_ENERGY
    for problem in problems:
        best = np.full(50, 3, dtype=np.int64)
        value = two_holds(
            mode,
            problem.state,
            problem.previous_level - 1,
            best,
            1.0,
            *kernel_args(problem),
            np.inf,
            STOP,
        )
        assert value == 1.0 and (best == 3).all()
        found = two_holds(
            mode,
            problem.state,
            problem.previous_level - 1,
            best,
            np.inf,
            *kernel_args(problem),
            -np.inf,
            GO,
        )  # a deadline long past
        assert found == np.inf and (best == 3).all()


def test_bound_preparation_at_a_stop_request_says_it_is_incomplete():
    _, (problem,) = n50_problems(Mpc1Config(), 1, seed=33)
    m, prm = problem.model, problem.parameters()
    args = (problem.x_ref_m, problem.v_ref_m_s, m.track_wp, m.track_w, prm[1], prm[2])
    assert prepare_tracking(*args, np.inf, GO)[1]
    assert not prepare_tracking(*args, np.inf, STOP)[1]
    assert not prepare_tracking(*args, -np.inf, GO)[1]


def test_two_shift_bound_at_a_stop_request_stops_within_one_look_and_stays_admissible():
    # A large energy weight: the bound tries many levels after each hold (longer calls).
    model, problems = n50_problems(Mpc1Config(w1=1e-2), 12, seed=34)
    long_calls = 0
    for problem in problems:
        prm, table = problem.parameters(), problem.shift_table_j
        coef, _ = prepare_tracking(
            problem.x_ref_m,
            problem.v_ref_m_s,
            model.track_wp,
            model.track_w,
            prm[1],
            prm[2],
            np.inf,
            GO,
        )
        off = table + np.diag(np.full(model.level_count, np.inf))
        x, v = problem.state
        args = (
            problem.x_ref_m,
            problem.v_ref_m_s,
            prm,
            model.powers,
            model.step_response,
            model.track_pwp,
            coef,
        )
        for k in range(model.level_count):
            call = (0, 50, x, v, k, model.forces_n, table, off[k].min(), off.min(), np.inf, *args)
            full, work = hold_or_two_shifts(*call, np.inf, GO)
            cut, cut_work = hold_or_two_shifts(*call, np.inf, STOP)
            assert 0.0 <= cut <= full and work <= model.level_count * 50**2 + 50
            # Stopped at the first look after CHECK_WORK: one hold length's work beyond.
            assert cut_work <= CHECK_WORK + model.level_count * 50
            long_calls += cut_work < work
    assert long_calls >= 3  # calls were cut short


@pytest.mark.parametrize("config", [Mpc1Config(), Mpc1Config(w1=1e-5)])
def test_a_solve_stopped_in_the_bound_preparation_has_an_admissible_lower_bound(config):
    model = MpcModel(SYSTEM, config.model_copy(update={"horizon_s": 0.4}))
    for problem in cold_problems(model, 6, seed=35):
        brute = problem.brute_force()
        stopped = problem.solve_exact(stop_flag=STOP.copy())
        assert stopped.nodes == 0 and stopped.stop_reason == "cancelled"
        assert 0.0 <= stopped.lower_bound <= brute.cost * (1 + 1e-12) <= stopped.cost * (1 + 1e-12)


@pytest.mark.parametrize("budget_s", [0.02, None])
def test_a_budgeted_step_holds_the_garbage_collector_off(monkeypatch, budget_s):
    seen = []
    original = MpcProblem.solve_exact

    def spy(self, *args, **kwargs):
        seen.append(gc.isenabled())
        return original(self, *args, **kwargs)

    monkeypatch.setattr(MpcProblem, "solve_exact", spy)
    config = Mpc1Config(w1=1e-5, sample_time_s=0.02, horizon_s=0.2, time_budget_s=budget_s)
    assert gc.isenabled()
    simulate(SimulationConfig(controller=config, duration_s=0.1), controller=Mpc(config))
    assert gc.isenabled()  # and on again after every step
    assert seen[0] and seen[1:] == [budget_s is None] * 5  # seen[0]: reset()'s kernel load
