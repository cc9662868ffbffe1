"""What an MPC2 step's status says: proven infeasible apart from stopped by a budget."""

from __future__ import annotations

import numpy as np

from ddc_core.config import Mpc2Config, SimulationConfig, SystemConfig
from ddc_core.mpc import MpcModel, MpcProblem
from ddc_core.reproduce.de_compare import collect_problems
from ddc_core.simulation import simulate


def test_a_stop_before_an_in_band_sequence_is_not_infeasible():
    model = MpcModel(SystemConfig(), Mpc2Config(horizon_s=0.4, delta_m=1e-3))
    # Up 5 mm and back: no held level meets the 1 mm band, but some sequence does.
    problem = MpcProblem(model, 0.0, 0.0, 1, [0.002, 0.005, 0.005, 0.002], np.zeros(4))
    stopped = problem.solve_exact(node_budget=1)
    assert stopped.violation_m > 0 and not stopped.optimal and not stopped.infeasible
    proven = problem.solve_exact()
    assert proven.optimal and proven.violation_m == 0 and not proven.infeasible
    # A band no sequence meets stays infeasible, also when proven within a budget.
    far = MpcProblem(model, 0.0, 0.0, 1, [0.05, 0.1, 0.1, 0.05], np.zeros(4))
    assert far.solve_exact().infeasible and far.brute_force().infeasible


def _config(budget_s=None):
    controller = {"kind": "mpc2", "delta_m": 1e-3, "horizon_s": 1.0}
    if budget_s is not None:
        controller["time_budget_s"] = budget_s
    return SimulationConfig.model_validate(
        {"controller": controller, "plant": {"kind": "ideal"}, "duration_s": 6.0}
    )


def test_budgeted_mpc2_stops_on_feasible_problems_are_not_infeasible():
    """N = 10, delta = 1 mm: the unbudgeted run proves every step feasible; a 1 us
    budget stops the searches of the same problems before an in-band sequence."""
    problems = collect_problems(_config(), every=1)
    assert all(violation == 0 for _, _, violation, _ in problems)
    stopped = [p.solve_exact(time_budget_s=1e-6) for p, *_ in problems]
    assert not any(r.infeasible for r in stopped)
    assert sum(r.violation_m > 0 and not r.optimal for r in stopped) > 0


def test_budgeted_run_counts_band_unreached_steps_apart():
    stats = simulate(_config(1e-6)).metrics.controller
    assert stats["band_unreached_steps"] > 0
    assert stats["infeasible_steps"] + stats["band_unreached_steps"] <= stats["steps"]
    assert simulate(_config()).metrics.controller["band_unreached_steps"] == 0
