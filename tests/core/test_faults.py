"""A stuck valve: exactly the levels it makes impossible, known or not to the controller."""

import itertools

import numpy as np
import pytest
from pydantic import ValidationError

from ddc_core.config import SimulationConfig, SystemConfig, ValveFault
from ddc_core.engine import ClosedLoop
from ddc_core.faults import StuckValve, impossible_levels
from ddc_core.levels import ForceLevels

LEVELS = ForceLevels.from_system(SystemConfig())


def _lines(level):
    return tuple(int(v) for v in LEVELS.lines[level - 1])


@pytest.mark.parametrize(
    ("chamber", "line", "mode"), list(itertools.product((1, 2, 3), (1, 2, 3), ("closed", "open")))
)
def test_a_stuck_valve_removes_exactly_the_levels_it_makes_impossible(chamber, line, mode):
    fault = ValveFault(chamber=chamber, line=line, mode=mode)
    bad = set(impossible_levels(LEVELS, fault).tolist())
    for level in range(1, 28):
        needs_valve = _lines(level)[chamber - 1] == line - 1
        assert (level in bad) == (needs_valve if mode == "closed" else not needs_valve)
    assert len(bad) == (9 if mode == "closed" else 18)
    valve = StuckValve(LEVELS, fault)
    for commanded, present in itertools.product(range(1, 28), repeat=2):
        applied = valve.actuate(commanded, present)
        assert applied not in bad
        changed = [i for i in range(3) if _lines(applied)[i] != _lines(commanded)[i]]
        assert changed in ([], [chamber - 1])  # only the faulty chamber differs
        if commanded not in bad:
            assert applied == commanded


def _run(fault, controller=None):
    moves = [(0.2, 0.0), (1.0, 0.05), (0.3, 0.05)]
    data = {
        "plant": {"kind": "hydraulic"},
        "fault": fault,
        "trajectory": {"segments": [{"duration_s": d, "target_m": x} for d, x in moves]},
    }
    if controller:
        data["controller"] = controller
    loop = ClosedLoop(SimulationConfig.model_validate(data))
    loop.advance(loop.end_t_s)
    t, _, _, levels = loop.recorder.table()
    return loop, t, levels


@pytest.mark.parametrize("controller", [None, {"kind": "mpc2"}])
def test_a_known_fault_drops_the_levels_and_an_unknown_one_is_overruled(controller):
    fault = {"chamber": 1, "line": 3, "mode": "closed", "from_s": 0.5}
    bad = impossible_levels(LEVELS, ValveFault(**fault))
    known, t, levels = _run(fault | {"known": True}, controller)
    after = levels[t > 0.6]
    assert not np.isin(after, bad).any()
    inner = known.controller.inner
    assert (inner.forces if controller is None else inner.model.forces_n).size == 18
    assert known.controller.stats()["levels_dropped"] == 9
    blind, t, levels = _run(fault, controller)
    assert not np.isin(levels[t > 0.6], bad).any()  # the valve overrules the command
    assert not hasattr(blind.controller, "inner")
    healthy, t_ok, levels_ok = _run(None, controller)
    assert np.isin(levels_ok[t_ok > 0.6], bad).any()  # unfaulted, those levels are used


def test_a_known_pid_sees_only_the_possible_levels():
    known, _, _ = _run({"chamber": 2, "line": 1, "mode": "open", "known": True})
    pid = known.controller.inner
    allowed = np.setdiff1d(
        np.arange(1, 28), impossible_levels(LEVELS, ValveFault(chamber=2, line=1, mode="open"))
    )
    np.testing.assert_array_equal(pid.forces, LEVELS.forces_n[allowed - 1])


def test_a_fault_on_a_valve_that_does_not_exist_is_refused():
    with pytest.raises(ValidationError, match="fault: chamber must be 1..3"):
        SimulationConfig.model_validate({"fault": {"chamber": 4, "line": 1, "mode": "open"}})
