"""The position sensor between the plant and the controllers (off by default).

:class:`Sensor` takes the true position (and velocity) every sensor period, in blocks
as the engine's kernels record them, and keeps what a controller called now would see:
the sample of ``delay_s`` ago, with noise, quantisation and, optionally, the velocity
estimated from the measured positions. The noise of sample ``i`` depends only on the
seed and ``i``, so every controller of one study draw meets the same noise sequence.
Every sample goes through one numba function (:func:`sensor_take`), from Python and from
the fused PID+FSA kernel alike, so both paths give the same numbers bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from .config_mismatch import SENSOR_PERIOD_S, SensorConfig
from .controllers.pid import PidFsa
from .engine_pid import _pid_decide
from .plant_kernels import _BETA, _L0, _VD, advance_hydraulic, advance_ideal
from .plants import Plant, PlantState

__all__ = [
    "Sensor",
    "noise_block",
    "sensor_take",
    "sensor_seen",
    "run_measured_samples",
    "NOISE_BLOCK",
]

#: Samples per independently seeded block of standard normal noise.
NOISE_BLOCK = 4096
# state: samples taken, last measured position (NaN before the first), filtered velocity.
_COUNT, _LAST_X, _V = 0, 1, 2
# params: noise sigma, resolution, estimate velocity (1/0), filter gain, sensor period.
_SIGMA, _RES, _EST, _GAIN, _PERIOD = 0, 1, 2, 3, 4


def noise_block(seed: int, block: int) -> np.ndarray:
    """Standard normal noise of samples ``block * NOISE_BLOCK ..`` (one block)."""
    return np.random.default_rng([seed, block]).standard_normal(NOISE_BLOCK)


@numba.njit(cache=True)
def sensor_take(state, history, params, x_true, v_true, noise):
    """Measure the next sample: noise, rounding to the resolution, the velocity filter;
    it goes into ``history`` (a ring of the last delay + 1 samples: x, v)."""
    x = x_true + params[_SIGMA] * noise
    if params[_RES] > 0.0:
        x = np.round(x / params[_RES]) * params[_RES]
    v = v_true
    last = state[_LAST_X]
    if params[_EST] > 0.0:
        if last == last:  # not the first sample (NaN before it): start at rest
            state[_V] += params[_GAIN] * ((x - last) / params[_PERIOD] - state[_V])
        v = state[_V]
    slot = int(state[_COUNT]) % history.shape[0]
    history[slot, 0] = x
    history[slot, 1] = v
    state[_LAST_X] = x
    state[_COUNT] += 1.0


@numba.njit(cache=True)
def sensor_seen(state, history):
    """The slot of the sample a controller sees now (delay samples before the newest)."""
    newest = int(state[_COUNT]) - 1
    return max(newest - (history.shape[0] - 1), 0) % history.shape[0]


@numba.njit(cache=True)
def _feed(state, history, params, x_true, v_true, noise):
    for i in range(x_true.shape[0]):
        sensor_take(state, history, params, x_true[i], v_true[i], noise[i])


class Sensor:
    """What the controllers measure of the plant.

    Parameters
    ----------
    config : SensorConfig
        Noise, resolution, velocity mode and filter, delay and seed.
    x0_m : float
        The true position at t = 0 (the load starts at rest); sample 0.
    """

    def __init__(self, config: SensorConfig, x0_m: float):
        self.config = config
        self.period_s = SENSOR_PERIOD_S
        delay = int(round(config.delay_s / self.period_s))
        tau = 1.0 / (2 * math.pi * config.velocity_cutoff_hz)
        gain = self.period_s / (tau + self.period_s)
        estimate = 1.0 if config.velocity == "estimated" else 0.0
        self.params = np.array(
            [config.position_noise_m, config.position_resolution_m, estimate, gain, self.period_s]
        )
        self.state = np.array([0.0, math.nan, 0.0])
        self.history = np.zeros((delay + 1, 2))
        self._block = (-1, np.empty(0))
        self.feed(np.array([x0_m]), np.zeros(1))

    @property
    def count(self) -> int:
        """Samples taken so far (sample 0 is the start)."""
        return int(self.state[_COUNT])

    def feed(self, x_m: np.ndarray, v_m_s: np.ndarray) -> None:
        """Take the next samples of the true position and velocity, in time order."""
        if x_m.size:
            noise = self.noise(self.count, x_m.size)
            _feed(self.state, self.history, self.params, x_m, v_m_s, noise)

    def measured(self, state: PlantState, level: int) -> PlantState:
        """The state a controller sees now: the delayed sample, with ``level`` applied."""
        x, v = self.history[sensor_seen(self.state, self.history)]
        return PlantState(float(x), float(v), state.pressures_pa, level)

    def noise(self, start: int, size: int) -> np.ndarray:
        """Standard normal noise of samples ``start .. start + size - 1`` (zeros without)."""
        out = np.zeros(size)
        if self.config.position_noise_m <= 0:
            return out
        i = 0
        while i < size:
            block, offset = divmod(start + i, NOISE_BLOCK)
            if self._block[0] != block:
                self._block = (block, noise_block(self.config.seed, block))
            take = min(size - i, NOISE_BLOCK - offset)
            out[i : i + take] = self._block[1][offset : offset + take]
            i += take
        return out


@numba.njit(cache=True)
def _measured_pid_block(
    hydraulic,
    k0,
    k1,
    s,
    u,
    shifting,
    current,
    ledger,
    memory,
    level_box,
    x_ref,
    gains,
    w4,
    fsa_every,
    plant_steps,
    stride,
    rec,
    rec_levels,
    rec_pos,
    sc,
    ad,
    bd,
    areas,
    dirs,
    line_p,
    level_p,
    level_lines,
    forces,
    model_sc,
    model_level_p,
    sensor_state,
    history,
    sensor_params,
    noise,
):
    """PID samples ``k0..k1-1`` deciding on the measured position; the sensor takes
    every row the plant records (its noise from ``noise``, in order)."""
    seen = np.empty(1)
    taken = 0
    for k in range(k0, k1):
        seen[0] = history[sensor_seen(sensor_state, history), 0]
        _pid_decide(
            k,
            seen,
            memory,
            level_box,
            x_ref,
            gains,
            w4,
            fsa_every,
            model_sc,
            areas,
            dirs,
            model_level_p,
            forces,
        )
        start = rec_pos
        if hydraulic:
            rec_pos = advance_hydraulic(
                s, u, shifting, current, ledger, level_box[0], plant_steps, stride, rec,
                rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p, level_lines,
            )  # fmt: skip
        else:
            rec_pos = advance_ideal(
                s, u, shifting, current, ledger, level_box[0], plant_steps, stride, rec,
                rec_levels, rec_pos, sc, ad, bd, areas, dirs, line_p, level_p, level_lines,
            )  # fmt: skip
        end = rec_pos if rec_pos >= 0 else -1 - rec_pos
        for r in range(start, end):
            sensor_take(sensor_state, history, sensor_params, rec[r, 0], rec[r, 1], noise[taken])
            taken += 1
        if rec_pos < 0:
            return rec_pos
    return rec_pos


def run_measured_samples(
    ctrl: PidFsa,
    plant: Plant,
    sensor: Sensor,
    x_ref: np.ndarray,
    plant_steps: int,
    stride: int,
    rec: np.ndarray,
    rec_levels: np.ndarray,
    rec_pos: int,
) -> tuple[int, int]:
    """:func:`~ddc_core.engine_pid.run_fused_samples` with the PID+FSA reading ``sensor``.

    The controller decides on the measured position with its own (nominal) model's
    volumes, bulk modulus and level pressures; the sensor takes every recorded row, as
    :meth:`Sensor.feed` does on the step-by-step path.
    """
    samples = len(x_ref)
    k0 = ctrl.steps % ctrl.fsa_every
    padded = np.empty(k0 + samples)
    padded[k0:] = x_ref
    level_box = np.array([ctrl.level_index], dtype=np.int64)
    model_sc = plant.sc.copy()
    system = ctrl.system
    model_sc[[_VD, _L0, _BETA]] = [
        system.dead_volume_m3,
        system.half_length_m,
        system.bulk_modulus_pa,
    ]
    rows = samples * plant_steps // stride + 2
    noise = sensor.noise(sensor.count, rows)
    steps_before = plant.steps
    kernel: Any = _measured_pid_block  # numba's Dispatcher is not typed for 35 arguments
    pos = kernel(
        plant.kernel is advance_hydraulic,
        k0,
        k0 + samples,
        plant.s,
        plant.u,
        plant.shifting,
        plant.current,
        plant.ledger,
        ctrl.memory,
        level_box,
        padded,
        ctrl.gains,
        ctrl.w4,
        ctrl.fsa_every,
        plant_steps,
        stride,
        rec,
        rec_levels,
        rec_pos,
        *plant.kernel_params(),
        ctrl.forces,
        model_sc,
        ctrl.level_p,
        sensor.state,
        sensor.history,
        sensor.params,
        noise,
    )
    begun = -(-(plant.steps - steps_before) // plant_steps)
    ctrl.steps += begun
    ctrl.level_index = int(level_box[0])
    return pos, begun
