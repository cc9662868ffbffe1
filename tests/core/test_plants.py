"""Plants against physics: rest positions, the exact ZOH solution, an independent stiff
(LSODA) solution of eq. 1-4, the energy balance and the compression loss of one shift."""

import numpy as np
import pytest
from scipy.integrate import odeint, solve_ivp

from ddc_core.config import PlantConfig, SimulationConfig, SystemConfig
from ddc_core.levels import ForceLevels, chamber_volumes
from ddc_core.plant_kernels import LEDGER_MOTION_LOSS, LEDGER_SHIFT_LOSS
from ddc_core.plants import Plant
from ddc_core.simulation import simulate

BAR = 1e5


def run_plant(plant: Plant, level: int, n_steps: int, stride: int = 1) -> np.ndarray:
    """Apply ``level`` for ``n_steps`` and return the recorded rows (x, v, F, p..., E...)."""
    rec = np.zeros((n_steps // stride, 3 + plant.n_chambers + plant.n_lines))
    rec_levels = np.zeros(len(rec), dtype=np.int64)
    pos = plant.advance(level, n_steps, rec, rec_levels, 0, stride)
    assert pos == len(rec)
    return rec


@pytest.mark.parametrize("kind", ["ideal", "hydraulic"])
@pytest.mark.parametrize("level", [1, 14, 27])
def test_constant_level_settles_at_force_over_stiffness(kind, level):
    system = SystemConfig()
    plant = Plant(system, kind, PlantConfig(kind=kind).resolved_step_s)
    plant.reset(level)
    rest = plant.levels.force(level) / system.stiffness_n_per_m
    # Start half-way to rest so the settling is a real transient (zeta ~ 0.08, tau ~ 6 s)
    # whose overshoot stays inside the stroke.
    plant.s[0] = 0.5 * rest if level != 14 else 0.05
    duration_s = 150.0 if kind == "ideal" else 60.0
    run_plant(plant, level, int(round(duration_s / plant.step_s)), stride=1000)
    tolerance = 1e-6 if kind == "ideal" else 1e-5
    assert plant.state.x_m == pytest.approx(rest, abs=tolerance)
    assert plant.state.v_m_s == pytest.approx(0.0, abs=tolerance)
    np.testing.assert_allclose(
        plant.state.pressures_pa,
        plant.levels.pressures_pa[level - 1],
        atol=1.0 if kind == "hydraulic" else 0.0,
    )


def test_ideal_plant_matches_the_linear_ode():
    system = SystemConfig()
    m, b, k = system.mass_kg, system.damping_ns_per_m, system.stiffness_n_per_m
    plant = Plant(system, "ideal", 1e-3)
    plant.reset(22, x_m=-0.02, v_m_s=0.03)
    force = plant.levels.force(22)
    rows = run_plant(plant, 22, 5000)
    t = np.arange(1, 5001) * 1e-3
    exact = solve_ivp(
        lambda _, y: [y[1], (force - b * y[1] - k * y[0]) / m],
        (0, 5.0),
        [-0.02, 0.03],
        t_eval=t,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
    )
    np.testing.assert_allclose(rows[:, 0], exact.y[0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(rows[:, 1], exact.y[1], rtol=0, atol=1e-10)
    # The recorded force is the level's force for the whole hold.
    np.testing.assert_array_equal(rows[:, 2], force)


class HydraulicReference:
    """Eq. 1-4 written out in numpy for an ODE solver, with the line energies as states.

    State: x, v, p_1..p_n, then energy drawn from and returned to each line.
    """

    def __init__(self, system: SystemConfig):
        self.s = system
        self.area = np.asarray(system.chamber_areas_m2)
        self.sign = np.asarray(system.chamber_directions, dtype=float)
        self.line_p = np.asarray(system.line_pressures_pa)
        self.n, self.m = len(self.area), len(self.line_p)

    def rhs(self, _t, y, lines):
        s, n, m = self.s, self.n, self.m
        x, v, p = y[0], y[1], y[2 : 2 + n]
        volume = s.dead_volume_m3 + self.area * (s.half_length_m + self.sign * x)
        drop = self.line_p[lines] - p
        flow = s.valve_kv * drop / (drop**2 + s.laminar_transition_pa**2) ** 0.25
        dy = np.zeros_like(y)
        dy[0] = v
        dy[1] = (
            np.dot(self.sign * self.area, p) - s.damping_ns_per_m * v - s.stiffness_n_per_m * x
        ) / s.mass_kg
        dy[2 : 2 + n] = s.bulk_modulus_pa / volume * (flow - self.sign * self.area * v)
        line_power = self.line_p[lines] * flow
        np.add.at(dy[2 + n : 2 + n + m], lines, np.maximum(line_power, 0.0))
        np.add.at(dy[2 + n + m :], lines, np.maximum(-line_power, 0.0))
        return dy

    def replay(self, times_s, levels, level_lines, y0):
        """Integrate piecewise between level switches; ``levels[k]`` acts on (t[k-1], t[k]].

        LSODA (``odeint``, stiff BDF when needed) at rtol 1e-9: it agrees with Radau to
        1e-8 mm on the whole trajectory and costs a seventh of its Python overhead.
        """
        switches = np.flatnonzero(np.diff(levels[1:])) + 1
        bounds = [0, *switches, len(times_s) - 1]
        atol = np.r_[1e-10, 1e-10, np.full(self.n, 1.0), np.full(2 * self.m, 1e-3)]
        y, xs = np.asarray(y0, dtype=float), [y0[0]]
        for a, b in zip(bounds[:-1], bounds[1:], strict=False):
            out, info = odeint(
                self.rhs,
                y,
                times_s[a : b + 1],
                tfirst=True,
                rtol=1e-9,
                atol=atol,
                args=(level_lines[levels[a + 1] - 1],),
                mxstep=100_000,
                full_output=True,
            )
            assert info["message"] == "Integration successful.", info["message"]
            y = out[-1]
            xs.extend(out[1:, 0])
        return np.array(xs), y


@pytest.mark.parametrize(
    "duration_s",
    [
        pytest.param(8.0, marks=pytest.mark.slow, id="8s"),  # the hold and the 0.1 m move
        pytest.param(None, marks=pytest.mark.slow, id="whole-trajectory"),
    ],
)
def test_hydraulic_plant_matches_lsoda_on_replayed_valve_commands(duration_s):
    config = SimulationConfig(
        plant=PlantConfig(kind="hydraulic"), duration_s=duration_s, output_rate_hz=1000.0
    )
    result = simulate(config)
    ts = result.timeseries
    levels = ts["level"].astype(int)
    assert np.count_nonzero(np.diff(levels)) > 50  # a real test: many valve switches
    table = ForceLevels.from_system(config.system)
    ref = HydraulicReference(config.system)
    y0 = np.r_[ts["x_m"][0], 0.0, table.pressures_pa[levels[0] - 1], np.zeros(6)]
    x_ref, y_end = ref.replay(ts["t_s"], levels, table.lines, y0)
    assert np.max(np.abs(x_ref - ts["x_m"])) < 0.05e-3
    assert np.max(np.abs(x_ref)) > 0.05  # the load did move
    energy = result.metrics.energy
    drawn_ref, returned_ref = y_end[5:8] * 1e-3, y_end[8:11] * 1e-3
    # The reference sums each valve's flow on its own: the ledger's per-valve view.
    np.testing.assert_allclose(energy.valve_line_drawn_kj, drawn_ref, rtol=0.005, atol=1e-3)
    np.testing.assert_allclose(energy.valve_line_returned_kj, returned_ref, rtol=0.005, atol=1e-3)
    net_ref = drawn_ref.sum() - returned_ref.sum()
    assert energy.net_kj == pytest.approx(net_ref, rel=0.005)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["hydraulic", "ideal"])
def test_energy_balance_closes_on_the_default_run(kind):
    result = simulate(SimulationConfig(plant=PlantConfig(kind=kind)))
    assert result.ok
    e = result.metrics.energy
    assert e.drawn_kj > 50.0 and e.shift_loss_kj > 10.0
    # What the balance leaves over is small against every flow it is made of, not only
    # against what was drawn.
    assert e.residual_fraction_of_drawn < 0.005
    assert abs(e.residual_kj) < 0.01 * e.net_kj
    assert abs(e.residual_kj) < 0.01 * e.valve_loss_kj
    # Piston work goes into the load: its mechanical energy and the damper.
    assert e.piston_work_kj > 1.0
    assert e.piston_work_kj == pytest.approx(
        e.mechanical_energy_change_kj + e.damper_loss_kj, rel=1e-4
    )
    assert result.metrics.e_used_kj == pytest.approx(e.net_kj)


@pytest.mark.parametrize("chamber, from_line, to_line", [(0, 0, 2), (0, 2, 0), (1, 1, 2)])
def test_isolated_shift_dissipates_half_dp_squared_volume_over_beta(chamber, from_line, to_line):
    # A huge mass holds the load still, so only the compression flow passes the valve.
    system = SystemConfig(mass_kg=1e9)
    plant = Plant(system, "hydraulic", 2e-4)
    table = plant.levels
    start_lines = np.array([1, 1, 1])
    start_lines[chamber] = from_line
    end_lines = start_lines.copy()
    end_lines[chamber] = to_line
    start = 1 + int(np.flatnonzero((table.lines == start_lines).all(axis=1))[0])
    end = 1 + int(np.flatnonzero((table.lines == end_lines).all(axis=1))[0])
    plant.reset(start)
    rows = run_plant(plant, end, 1000)  # 200 ms
    assert abs(plant.state.x_m) < 1e-5
    dp = system.line_pressures_pa[to_line] - system.line_pressures_pa[from_line]
    volume = chamber_volumes(system, 0.0)[chamber]
    expected_j = 0.5 * dp**2 * volume / system.bulk_modulus_pa
    assert plant.ledger[LEDGER_SHIFT_LOSS] == pytest.approx(expected_j, rel=0.03)
    assert plant.ledger[LEDGER_MOTION_LOSS] < 0.01 * expected_j
    # The paper allows 50 ms per shift: the chamber is within 1 bar of its line by then.
    p = rows[:, 3 + chamber]
    settled = np.abs(p - system.line_pressures_pa[to_line]) < 1 * BAR
    assert settled[249:].all()  # 50 ms = 250 steps
    assert not settled[0]
    assert plant.current[1] == 1 and plant.current[3] == 2
