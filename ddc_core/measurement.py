"""The position sensor between the plant and the controllers (off by default).

:class:`Sensor` takes the true position (and velocity) every sensor period, in blocks
as the engine's kernels record them, and keeps what a controller called now would see:
the sample of ``delay_s`` ago, with noise, quantisation and, optionally, the velocity
estimated from the measured positions. The noise of sample ``i`` depends only on the
seed and ``i``, so every controller of one study draw meets the same noise sequence.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from .config_mismatch import SENSOR_PERIOD_S, SensorConfig
from .plants import PlantState

__all__ = ["Sensor", "noise_block", "NOISE_BLOCK"]

#: Samples per independently seeded block of standard normal noise.
NOISE_BLOCK = 4096


def noise_block(seed: int, block: int) -> np.ndarray:
    """Standard normal noise of samples ``block * NOISE_BLOCK ..`` (one block)."""
    return np.random.default_rng([seed, block]).standard_normal(NOISE_BLOCK)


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
        self.delay_samples = int(round(config.delay_s / self.period_s))
        tau = 1.0 / (2 * math.pi * config.velocity_cutoff_hz)
        self._gain = self.period_s / (tau + self.period_s)
        self.count = 0
        self._block = (-1, np.empty(0))
        x0 = self._position(np.array([x0_m]))
        self._last_x = float(x0[0])
        self._v_filtered = 0.0
        self._x_hist = x0
        self._v_hist = np.zeros(1)

    def feed(self, x_m: np.ndarray, v_m_s: np.ndarray) -> None:
        """Take the next samples of the true position and velocity, in time order."""
        if x_m.size == 0:
            return
        x = self._position(x_m)
        if self.config.velocity == "estimated":
            diff = np.diff(x, prepend=self._last_x) / self.period_s
            a = self._gain
            v, _ = lfilter([a], [1.0, a - 1.0], diff, zi=[(1.0 - a) * self._v_filtered])
            self._v_filtered = float(v[-1])
        else:
            v = np.asarray(v_m_s, dtype=float)
        self._last_x = float(x[-1])
        keep = self.delay_samples + 1
        self._x_hist = np.concatenate([self._x_hist, x])[-keep:]
        self._v_hist = np.concatenate([self._v_hist, v])[-keep:]

    def measured(self, state: PlantState, level: int) -> PlantState:
        """The state a controller sees now: the delayed sample, with ``level`` applied."""
        return PlantState(float(self._x_hist[0]), float(self._v_hist[0]), state.pressures_pa, level)

    def _position(self, x_m: np.ndarray) -> np.ndarray:
        """Noisy, quantised samples ``count ..`` of the position; moves ``count`` on."""
        c = self.config
        x = np.array(x_m, dtype=float)
        if c.position_noise_m > 0:
            x += c.position_noise_m * self._noise(self.count, x.size)
        self.count += x.size
        if c.position_resolution_m > 0:
            x = np.round(x / c.position_resolution_m) * c.position_resolution_m
        return x

    def _noise(self, start: int, size: int) -> np.ndarray:
        """Standard normal noise of samples ``start .. start + size - 1``."""
        out = np.empty(size)
        i = 0
        while i < size:
            block, offset = divmod(start + i, NOISE_BLOCK)
            if self._block[0] != block:
                self._block = (block, noise_block(self.config.seed, block))
            take = min(size - i, NOISE_BLOCK - offset)
            out[i : i + take] = self._block[1][offset : offset + take]
            i += take
        return out
