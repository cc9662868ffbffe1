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

import numba
import numpy as np

from .config_mismatch import SENSOR_PERIOD_S, SensorConfig
from .plants import PlantState

__all__ = [
    "Sensor",
    "noise_block",
    "sensor_take",
    "sensor_seen",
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
            # Contiguous, so that one compiled _feed serves every call: a column of the
            # record is strided, except when it holds one row.
            x, v = np.ascontiguousarray(x_m), np.ascontiguousarray(v_m_s)
            _feed(self.state, self.history, self.params, x, v, noise)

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
