"""The DE ladder scores every rung on one problem set stratified over the trajectory."""

from __future__ import annotations

from ddc_core.config import SimulationConfig
from ddc_core.reproduce.de_compare import STRATA, collect_problems, de_ladder, stratify, stratum

CONFIG = SimulationConfig.model_validate(
    {"controller": {"kind": "mpc1", "w1": 1e-5}, "plant": {"kind": "ideal"}}
)


def test_every_rung_scores_the_same_stratified_problems():
    ladder = de_ladder(CONFIG, per_stratum=7, ladder=[(5, 5), (20, 8)])
    low, high = ladder["rungs"]
    assert low["problem_ids"] == high["problem_ids"]
    assert low["problems"] == high["problems"] == 21
    assert ladder["strata"] == {"hold": 7, "move": 7, "transition": 7}
    for rung in (low, high):
        assert all(rung[f"optimum_share_{name}"] is not None for name in STRATA)
        assert rung["exact_never_worse"]
        if rung["excess_median"] is not None:
            assert rung["excess_median"] <= rung["excess_p75"] <= rung["excess_p90"]


def test_strata_span_the_trajectory():
    problems = collect_problems(CONFIG, 1)
    ids = stratify(problems, 7)
    assert ids == sorted(ids) and len(set(ids)) == 21
    kinds = [stratum(problems[i][0]) for i in ids]
    # Not the opening hold only: problems from the first to the last part of the run.
    assert ids[0] < 0.1 * len(problems) and ids[-1] > 0.9 * len(problems)
    for name in STRATA:
        picked = [i for i, k in zip(ids, kinds, strict=True) if k == name]
        assert len(picked) == 7 and picked[-1] - picked[0] > 0.5 * len(problems)
