"""Trajectory presets offered by the dashboard; each starts and ends at rest at x = 0,
so that the live session can loop it without a jump."""

from __future__ import annotations

import numpy as np

from ddc_core.config import TrajectoryConfig, TrajectorySegment
from ddc_core.trajectory import quintic_blend

__all__ = ["TRAJECTORY_PRESETS", "DEFAULT_TRAJECTORY"]


def _chain(moves: list[tuple[float, float]]) -> TrajectoryConfig:
    return TrajectoryConfig(
        segments=[TrajectorySegment(duration_s=d, target_m=x) for d, x in moves]
    )


def _sine(amplitude_m: float, frequency_hz: float, cycles: int) -> TrajectoryConfig:
    """A sine eased in over its first cycle and out over its last (quintic envelope),
    so that it starts and ends at rest."""
    period = 1.0 / frequency_hz
    t = np.linspace(0.0, cycles * period, int(cycles * period * 50) + 1)
    ramp = np.clip(np.minimum(t, t[-1] - t) / period, 0.0, 1.0)
    envelope = quintic_blend(ramp)
    x = amplitude_m * envelope * np.sin(2 * np.pi * frequency_hz * t)
    x[-1] = 0.0
    return TrajectoryConfig(samples=[(float(a), float(b)) for a, b in zip(t, x, strict=False)])


DEFAULT_TRAJECTORY = "paper test trajectory (38 s)"
TRAJECTORY_PRESETS: dict[str, TrajectoryConfig] = {
    DEFAULT_TRAJECTORY: TrajectoryConfig(),
    "steps +-50 mm (16 s)": _chain(
        [(1, 0.0), (2, 0.05), (3, 0.05), (2, -0.05), (3, -0.05), (2, 0.0), (3, 0.0)]
    ),
    "sine 50 mm, 0.25 Hz (20 s)": _sine(0.05, 0.25, 5),
    "fine steps +-5 mm (12 s)": _chain(
        [(1, 0.0), (1, 0.005), (2, 0.005), (1, -0.005), (2, -0.005), (1, 0.0), (4, 0.0)]
    ),
}
