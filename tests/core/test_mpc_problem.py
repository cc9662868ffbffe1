"""The MPC step problem: prediction, cost terms and the public API's checks."""

import numpy as np
import pytest

from ddc_core.config import Mpc1Config, Mpc2Config, SystemConfig, TrajectoryConfig
from ddc_core.levels import ForceLevels
from ddc_core.mpc import MpcModel, MpcProblem
from ddc_core.plants import zoh_matrices
from ddc_core.trajectory import Trajectory

SYSTEM = SystemConfig()
# No deadline, no stop request (the kernels' arguments).
NO_DEADLINE = (np.inf, np.zeros(1, dtype=np.int64))


def test_cost_terms_match_an_independent_computation():
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.3, w1=2e-5, w2=50.0))
    levels = ForceLevels.from_system(SYSTEM)
    x0, v0, prev = 0.03, -0.02, 5
    xr, vr = np.array([0.031, 0.033, 0.034]), np.array([0.01, 0.02, 0.0])
    problem = MpcProblem(model, x0, v0, prev, xr, vr)
    seq = np.array([7, 7, 20])
    a, b = zoh_matrices(SYSTEM, 0.1)
    s, energy, tracking, k_prev = np.array([x0, v0]), 0.0, 0.0, prev
    table = levels.shift_loss_table(x0)
    for n, k in enumerate(seq):
        s = a @ s + b * levels.force(k)
        energy += table[k_prev - 1, k - 1] + levels.throttle_coefficient() * 0.1 * abs(s[1]) ** 3
        tracking += 50.0 * (xr[n] - s[0]) ** 2 + (vr[n] - s[1]) ** 2
        k_prev = k
    cost, violation = problem.evaluate(seq)
    assert cost[0] == pytest.approx((2e-5 * energy + tracking) / 0.3, rel=1e-12)
    assert violation[0] == 0.0


def test_shift_table_equals_levels_table_at_the_position():
    model = MpcModel(SYSTEM, Mpc1Config())
    for x in (-0.2, 0.0, 0.137):
        np.testing.assert_allclose(
            model.shift_table(x),
            ForceLevels.from_system(SYSTEM).shift_loss_table(x),
            rtol=1e-12,
            atol=1e-9,
        )


def test_mpc2_violation_is_the_largest_excess_over_delta():
    model = MpcModel(SYSTEM, Mpc2Config(horizon_s=0.2, delta_m=1e-3))
    x_ref = np.array([0.0, 0.01])
    problem = MpcProblem(model, 0.0, 0.0, 14, x_ref, [0.0, 0.0])
    cost, violation = problem.evaluate([[14, 14], [27, 27]])
    a, b = zoh_matrices(SYSTEM, 0.1)
    for i, k in enumerate((14, 27)):
        s1 = b * model.forces_n[k - 1]
        s2 = a @ s1 + b * model.forces_n[k - 1]
        excess = np.abs(x_ref - [s1[0], s2[0]]) - 1e-3
        assert violation[i] == pytest.approx(max(excess.max(), 0.0), rel=1e-12)
    assert violation[1] < violation[0]
    assert cost[0] < cost[1]  # holding the level: no shift loss


def test_reference_preview_samples_t_plus_n_ts():
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.5))
    ref = Trajectory(TrajectoryConfig())
    problem = MpcProblem.from_reference(model, 3.0, 0.0, 0.0, 14, ref)
    x_ref, v_ref = ref.sample(3.0 + 0.1 * np.arange(1, 6))
    np.testing.assert_array_equal(problem.x_ref_m, x_ref)
    np.testing.assert_array_equal(problem.v_ref_m_s, v_ref)


def test_tracking_bound_is_the_continuous_least_squares_minimum():
    """W_R of the model gives min over unbounded forces of the remaining tracking cost."""
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.6, w2=100.0))
    rng = np.random.default_rng(3)
    for r in (1, 3, 6):
        s = rng.normal(size=2) * [0.05, 0.05]
        rr = rng.normal(size=2 * r) * 0.05
        h = np.zeros((2 * r, r))
        for row in range(r):
            for col in range(row + 1):
                h[2 * row : 2 * row + 2, col] = model.powers[row - col] @ model.b
        p = model.powers[1 : r + 1].reshape(2 * r, 2)
        q = np.tile([np.sqrt(100.0), 1.0], r)
        u, *_ = np.linalg.lstsq(q[:, None] * h, q * (rr - p @ s), rcond=None)
        least = np.sum((q * (rr - p @ s - h @ u)) ** 2)
        z = rr - p @ s
        w = model.track_w[r, : 2 * r, : 2 * r]
        assert z @ w @ z == pytest.approx(least, rel=1e-6, abs=1e-12)


def test_velocity_and_throttle_bound_is_the_per_sample_minimum():
    """coef[d, 6]: sum over samples after d of min_v wt (v_ref - v)^2 + ct abs(v)^3."""
    from ddc_core.mpc.bounds import prepare_tracking

    model = MpcModel(SYSTEM, Mpc1Config(w1=1e-4, sample_time_s=0.02, horizon_s=0.12))
    v_ref = np.array([0.05, -0.03, 0.0, 0.12, -0.2, 0.01])
    problem = MpcProblem(model, 0.0, 0.0, 14, np.zeros(6), v_ref)
    ct, wt = problem.parameters()[1:3]
    coef, complete = prepare_tracking(
        problem.x_ref_m, v_ref, model.track_wp, model.track_w, ct, wt, *NO_DEADLINE
    )
    assert complete
    grid = np.linspace(-0.3, 0.3, 600_001)
    least = [np.min(wt * (vr - grid) ** 2 + ct * np.abs(grid) ** 3) for vr in v_ref]
    expected = np.cumsum(least[::-1])[::-1]
    assert ct > 0 and coef[0, 6] > 0.1 * wt * np.sum(v_ref**2)  # the throttling counts
    np.testing.assert_allclose(coef[:6, 6], expected, rtol=1e-6)
    assert np.all(coef[:6, 6] <= expected) and coef[6, 6] == 0.0  # never above the grid's
    no_energy = MpcProblem(
        MpcModel(SYSTEM, Mpc1Config(w1=0.0, horizon_s=0.6)), 0.0, 0.0, 14, np.zeros(6), v_ref
    )
    ct0, wt0 = no_energy.parameters()[1:3]
    assert not prepare_tracking(
        no_energy.x_ref_m, v_ref, model.track_wp, model.track_w, ct0, wt0, *NO_DEADLINE
    )[0][:, 6].any()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"previous_level": 0}, "previous_level"),
        ({"x_ref_m": np.zeros(4)}, "x_ref_m"),
    ],
)
def test_bad_input_names_the_field(kwargs, message):
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.3))
    args = {
        "x_m": 0.0,
        "v_m_s": 0.0,
        "previous_level": 3,
        "x_ref_m": np.zeros(3),
        "v_ref_m_s": np.zeros(3),
    } | kwargs
    with pytest.raises(ValueError, match=message):
        MpcProblem(model, **args)


def test_evaluate_rejects_levels_out_of_range():
    model = MpcModel(SYSTEM, Mpc1Config(horizon_s=0.2))
    problem = MpcProblem(model, 0.0, 0.0, 3, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="levels: must be 1..27"):
        problem.evaluate([[0, 3]])
    with pytest.raises(ValueError, match="levels: needs 2 columns"):
        problem.evaluate([[1, 2, 3]])


def test_two_shift_bound_never_exceeds_the_optimum_and_beats_one_shift():
    """hold_or_two_shifts from the start of a problem <= its brute-force optimum."""
    from ddc_core.mpc.bounds import hold_or_shift, hold_or_two_shifts, prepare_tracking
    from ddc_core.mpc.cold import cold_problems

    model = MpcModel(SYSTEM, Mpc1Config(w1=1e-4, sample_time_s=0.02, horizon_s=0.06))
    stronger = 0
    for problem in cold_problems(model, 16, seed=24):
        prm = problem.parameters()
        table = problem.shift_table_j
        k = problem.previous_level - 1
        off = table + np.diag(np.full(model.level_count, np.inf))
        coef, _ = prepare_tracking(
            problem.x_ref_m,
            problem.v_ref_m_s,
            model.track_wp,
            model.track_w,
            prm[1],
            prm[2],
            *NO_DEADLINE,
        )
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
        two, _ = hold_or_two_shifts(
            0,
            3,
            x,
            v,
            k,
            model.forces_n,
            table,
            off[k].min(),
            off.min(),
            np.inf,
            *args,
            *NO_DEADLINE,
        )
        one = hold_or_shift(0, 3, x, v, model.forces_n[k], prm[0] * off[k].min(), np.inf, *args)
        optimum = problem.brute_force().cost
        assert 0.0 <= two <= optimum * (1 + 1e-12)
        stronger += two > one * (1 + 1e-6)
    assert stronger >= 3
