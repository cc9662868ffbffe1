"""The position sensor between the plant and the controllers (off by default).

:class:`Sensor` takes the true position (and velocity) every sensor period, in blocks
as the engine's kernels record them, and keeps what a controller called now would see:
the sample of ``delay_s`` ago, with noise, quantisation and, optionally, the velocity
estimated from the measured positions. The noise of sample ``i`` depends only on the
seed and ``i``, so every controller of one study draw meets the same noise sequence.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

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
        self._estimate = config.velocity == "estimated"
        self.count = 0
        self._block = (-1, np.empty(0))
        self._v_filtered = 0.0
        self._last_x = math.nan  # sample 0 starts the difference at zero velocity
        x0, _ = self._sample(x0_m, 0.0)
        self._history: deque[tuple[float, float]] = deque([(x0, 0.0)], self.delay_samples + 1)

    def feed(self, x_m: np.ndarray, v_m_s: np.ndarray) -> None:
        """Take the next samples of the true position and velocity, in time order.

        Sample by sample in plain floats, so how the samples are split into calls
        changes no number.
        """
        for x_true, v_true in zip(x_m.tolist(), v_m_s.tolist(), strict=True):
            self._history.append(self._sample(x_true, v_true))

    def measured(self, state: PlantState, level: int) -> PlantState:
        """The state a controller sees now: the delayed sample, with ``level`` applied."""
        x, v = self._history[0]
        return PlantState(x, v, state.pressures_pa, level)

    def _sample(self, x_true: float, v_true: float) -> tuple[float, float]:
        """Measure sample ``count``: noise, rounding to the resolution, velocity filter."""
        c = self.config
        x = x_true
        if c.position_noise_m > 0:
            block, offset = divmod(self.count, NOISE_BLOCK)
            if self._block[0] != block:
                self._block = (block, noise_block(c.seed, block))
            x = x + c.position_noise_m * float(self._block[1][offset])
        self.count += 1
        if c.position_resolution_m > 0:
            x = round(x / c.position_resolution_m) * c.position_resolution_m
        if self._estimate and self._last_x == self._last_x:  # not sample 0
            diff = (x - self._last_x) / self.period_s
            self._v_filtered += self._gain * (diff - self._v_filtered)
            v_true = self._v_filtered
        self._last_x = x
        return x, v_true
