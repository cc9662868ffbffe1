"""Exports in the page's units, with the settings in effect; tries without foreign fields."""

import csv
import io
import json

import numpy as np
import pytest

from ddc_core.config import Mpc2Config, SimulationConfig
from web.controls import ControlValues
from web.export import trials_csv, trials_json, window_csv, window_json
from web.trials import Trial

HISTORY = {
    "t_s": np.array([0.0, 0.02]),
    "x_m": np.array([0.001, 0.002]),
    "x_ref_m": np.array([0.0015, 0.0025]),
    "level": np.array([14.0, 15.0]),
    "power_w": np.array([1500.0, -250.0]),
    "energy_j": np.array([3000.0, 3100.0]),
    "p1_pa": np.array([1.8e7, 2e6]),
    "p2_pa": np.array([1e7, 1e7]),
}
CONFIG = SimulationConfig(controller=Mpc2Config(delta_m=3e-3), plant={"kind": "hydraulic"})


def test_the_window_csv_is_in_mm_bar_kw_and_carries_the_settings():
    text = window_csv(HISTORY, CONFIG, "paper test trajectory (38 s)").decode()
    comments = [line for line in text.splitlines() if line.startswith("#")]
    assert "# controller: mpc2" in comments and "# delta_mm: 3" in comments
    assert "# plant: hydraulic" in comments
    assert "# trajectory: paper test trajectory (38 s)" in comments
    rows = list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))
    assert list(rows[0]) == [
        "t_s", "x_mm", "x_ref_mm", "e_mm", "level", "power_kw", "energy_kj", "p1_bar", "p2_bar"
    ]  # fmt: skip
    assert float(rows[0]["p1_bar"]) == 180.0 and float(rows[1]["p1_bar"]) == 20.0
    assert float(rows[0]["x_mm"]) == 1.0 and float(rows[0]["e_mm"]) == 0.5
    assert float(rows[1]["power_kw"]) == -0.25 and float(rows[1]["energy_kj"]) == 3.1


def test_the_window_json_names_the_settings_and_the_columns_units():
    data = json.loads(window_json(HISTORY, CONFIG))
    assert data["settings"]["controller"] == "mpc2" and data["settings"]["delta_mm"] == "3"
    assert data["columns"]["p2_bar"] == [100.0, 100.0]
    assert data["config"]["controller"]["delta_m"] == pytest.approx(3e-3)


def test_a_try_row_has_only_its_own_controllers_tuning_without_float_noise():
    pid = Trial(1, ControlValues(controller="PID+FSA", w4=75.0), 0.0, 38.0, 1.3, 3.4, 0.1 + 0.2, 12)
    mpc2 = Trial(2, ControlValues(controller="MPC2", delta_mm=3.0), 38.0, 76.0, 1.0, 2.2, 0.5, 67)
    rows = list(csv.DictReader(io.StringIO(trials_csv([pid, mpc2]).decode())))
    assert rows[0]["w4"] == "75.0" and rows[0]["w1"] == "" and rows[0]["delta_mm"] == ""
    assert rows[0]["p_used_kw"] == "0.3"  # not 0.30000000000000004
    assert rows[1]["delta_mm"] == "3.0" and rows[1]["w4"] == "" and rows[1]["sample_time_s"]
    records = json.loads(trials_json([pid, mpc2]))
    assert "w1" not in records[0] and records[1]["delta_mm"] == 3.0


def test_the_last_whole_loop_is_cut_from_the_kept_window():
    from web.export import last_loop, recent

    t = np.arange(0.0, 50.0, 0.02)
    history = {"t_s": t, "x_m": np.zeros(t.size), "x_ref_m": np.zeros(t.size)}
    loop = last_loop(history, 0.0, 38.0)
    assert loop["t_s"][0] == pytest.approx(0.0) and loop["t_s"][-1] == pytest.approx(38.0)
    assert last_loop(recent(history, 30.0), 0.0, 38.0) is None  # 20..50 s: no whole loop
    shifted = last_loop(history, 10.0, 38.0)  # loops from 10 s: 10..48 s is the last whole one
    assert (shifted["t_s"][0], shifted["t_s"][-1]) == pytest.approx((10.0, 48.0))
    assert recent(history, 10.0)["t_s"][0] == pytest.approx(39.98)
