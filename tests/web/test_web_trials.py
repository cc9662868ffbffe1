"""Tries: one per whole loop of the trajectory, and partial ones flagged."""

import pytest

from ddc_core.config import PidFsaConfig, SimulationConfig
from ddc_core.simulation import simulate
from web.controls import ControlValues
from web.live import LiveSimulation
from web.trials import TrialTracker


def run(sim: LiveSimulation, tracker: TrialTracker, until_s: float, values: ControlValues):
    while sim.t_s < until_s - 1e-9:
        sim.advance(sim.t_s + 0.1)
        ref = sim.reference
        tracker.observe(sim.frame(), sim.history(), values, (ref.t0_s, ref.period_s))


def test_each_whole_loop_is_one_try_that_matches_a_batch_run_of_the_trajectory():
    config = SimulationConfig(controller=PidFsaConfig(w4=75.0))
    sim, tracker = LiveSimulation(config), TrialTracker()
    values = ControlValues(w4=75.0)
    run(sim, tracker, 80.0, values)
    first, second = tracker.trials[:2]
    assert (first.start_s, first.end_s) == pytest.approx((0.0, 38.0))
    assert (second.start_s, second.end_s) == pytest.approx((38.0, 76.0))
    assert first.whole and second.whole and first.values.w4 == 75.0
    assert tracker.reason == "new loop" and tracker.since_s == pytest.approx(76.0)
    batch = simulate(config).metrics
    assert first.e_rms_mm == pytest.approx(batch.e_rms_mm, rel=0.05)
    assert first.e_max_mm == pytest.approx(batch.e_max_mm, rel=0.05)
    assert first.n_shift == pytest.approx(batch.n_shift, abs=5)
    assert first.p_used_kw == pytest.approx(batch.p_used_kw, rel=0.05)


def test_a_dropped_try_is_not_kept_and_the_next_change_keeps_one_again():
    sim, tracker = LiveSimulation(SimulationConfig()), TrialTracker()
    run(sim, tracker, 3.0, ControlValues())
    tracker.drop_before(sim.settings_version + 1)  # a page's address asks for these
    sim.request(SimulationConfig(controller=PidFsaConfig(w4=10.0)))
    run(sim, tracker, 6.0, ControlValues(w4=10.0))
    assert tracker.trials == [] and tracker.since_s == pytest.approx(3.0, abs=0.15)
    sim.request(SimulationConfig(controller=PidFsaConfig(w4=20.0)))
    run(sim, tracker, 9.0, ControlValues(w4=20.0))
    (kept,) = tracker.trials  # only the span between the two changes
    assert kept.values.w4 == 10.0 and kept.end_s == pytest.approx(6.0, abs=0.15)


def test_settings_asked_before_the_first_frame_drop_no_later_try():
    sim, tracker = LiveSimulation(SimulationConfig()), TrialTracker()
    tracker.drop_before(sim.settings_version + 1)
    sim.request(SimulationConfig(controller=PidFsaConfig(w4=10.0)))
    run(sim, tracker, 3.0, ControlValues(w4=10.0))
    sim.request(SimulationConfig(controller=PidFsaConfig(w4=20.0)))
    run(sim, tracker, 6.0, ControlValues(w4=20.0))
    (kept,) = tracker.trials
    assert kept.values.w4 == 10.0 and kept.start_s == 0.0


def test_a_change_mid_loop_leaves_two_partial_tries_then_whole_ones_again():
    sim, tracker = LiveSimulation(SimulationConfig()), TrialTracker()
    run(sim, tracker, 10.0, ControlValues())
    sim.request(SimulationConfig(controller=PidFsaConfig(w4=10.0)))
    run(sim, tracker, 80.0, ControlValues(w4=10.0))
    spans = [(round(t.start_s, 1), round(t.end_s, 1), t.whole) for t in tracker.trials]
    assert spans[0][2] is False and spans[0][1] == pytest.approx(10.0, abs=0.15)
    assert spans[1][1:] == (38.0, False)  # begun mid-loop: partial
    assert spans[2] == (38.0, 76.0, True)
