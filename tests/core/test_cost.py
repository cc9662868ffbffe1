"""The cost model against measured work, over a grid of levels, horizons, solvers, plants;
and ``ddc simulate`` pricing a run like the job API."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ddc_core import SimulationConfig
from ddc_core.cost import (
    CALIBRATION_FACTOR,
    Budget,
    calibration_grid,
    estimate_cost,
    first_excess,
    measured_work_s,
    short_run,
    warm_up,
)
from ddc_core.cost import SYSTEMS_BY_LEVELS as SYSTEMS
from ddc_core.errors import InputError
from ddc_core.simulate_args import price_run


@pytest.mark.slow  # runs and times a grid of short runs
def test_the_estimate_stays_within_the_stated_factor_of_the_measured_work():
    warm_up()
    rows, off = [], []
    for name, body in calibration_grid(small=True):
        config = short_run(body, 2)
        estimate, measured = estimate_cost(config).work_s, measured_work_s(config)
        ratio = estimate / measured
        rows.append(name)
        if not 1 / CALIBRATION_FACTOR <= ratio <= CALIBRATION_FACTOR:
            off.append(f"{name}: estimate {estimate:.4f} s, measured {measured:.4f} s")
    levels = {int(n.split("K=")[1].split()[0]) for n in rows}
    horizons = {int(n.split("N=")[1].split()[0]) for n in rows if "N=" in n}
    assert levels == {8, 27, 64, 243, 729, 4096} and {1, 50} <= horizons
    assert not off, off


def _config(body: dict) -> SimulationConfig:
    return SimulationConfig.model_validate(body)


def test_the_4096_level_600_s_run_and_the_big_de_run_are_priced_over_five_minutes():
    levels = _config({"system": SYSTEMS[4096], "controller": {"kind": "mpc1"}, "duration_s": 600})
    de = _config(
        {
            "controller": {
                "kind": "mpc1",
                "solver": "de",
                "horizon_s": 1.0,
                "de_maxiter": 200,
                "de_popsize": 100,
            }
        }
    )
    cases = ((levels, "system.chamber_areas_m2", "4096"), (de, "controller.de_maxiter", "27"))
    for config, field, count in cases:
        excess = first_excess(config, estimate_cost(config), Budget(max_work_s=300))
        assert excess is not None and excess.field == field, excess
        assert excess.estimate > 300 and excess.limit == 300
        assert f"s of CPU ({count} force levels)" in excess.message


def test_work_grows_with_levels_horizon_and_stops_at_the_time_budget():
    def work(levels: int, n: int, **ctrl) -> float:
        body = {"kind": "mpc1", "horizon_s": round(0.1 * n, 10), **ctrl}
        return estimate_cost(
            _config({"system": SYSTEMS[levels], "controller": body, "duration_s": 10})
        ).work_s

    assert work(27, 5) < work(729, 5) < work(4096, 5)
    assert work(27, 5) < work(27, 20) < work(27, 50)
    assert work(27, 50, time_budget_s=0.01) < work(27, 50)
    assert work(27, 50, node_budget=100) < work(27, 50)


def test_a_tiny_step_is_a_huge_estimate_not_an_overflow():
    config = _config({"plant": {"step_s": 1e-300}, "duration_s": 1})
    excess = first_excess(config, estimate_cost(config), Budget(max_plant_steps=1e8))
    assert excess is not None and excess.field == "plant.step_s"
    assert excess.estimate == pytest.approx(1e300)


@pytest.mark.parametrize("kind", ["pid", "mpc1"])
def test_a_run_within_every_limit_has_no_excess(kind):
    config = _config({"controller": {"kind": kind}, "duration_s": 1})
    assert first_excess(config, estimate_cost(config), Budget(1e8, 1e7, 300, 1 << 30)) is None


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ddc_cli", "simulate", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "args, words",
    [
        (["--plant-step", "1e-300"], "too many to run at all"),
        (["--plant-step", "1e-9", "--duration", "1"], "1e+09 plant steps, more than the limit"),
    ],
)
def test_ddc_simulate_refuses_a_run_over_the_budget_in_one_line(args, words):
    result = _cli(*args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --plant-step: ") and words in lines[0]


def test_force_lifts_the_budget_knowingly_and_a_long_run_is_warned_about():
    over = _config({"plant": {"step_s": 1e-9}, "duration_s": 1})
    with pytest.raises(InputError, match="--force runs it anyway"):
        price_run(over, force=False)
    assert "estimated at about 500 s of CPU" in (price_run(over, force=True) or "")
    assert price_run(_config({"duration_s": 1}), force=False) is None
    with pytest.raises(InputError, match="too many to run at all"):
        price_run(_config({"plant": {"step_s": 1e-300}}), force=True)
