"""What the dashboard's controls mean: from slider positions to a SimulationConfig.

Kept apart from the viser widgets so that the mapping is unit-tested: log sliders
(whose lowest position means "off", i.e. weight 0), the horizon snapped to a whole
number of controller steps, and the controller, plant and trajectory choices.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass

from ddc_core.config import CONTROLLER_LABELS as CORE_LABELS
from ddc_core.config import (
    Mpc1Config,
    Mpc2Config,
    PidFsaConfig,
    PlantConfig,
    SimulationConfig,
    snap_horizon_s,
)

from .presets import DEFAULT_TRAJECTORY, TRAJECTORY_PRESETS

__all__ = [
    "SPEEDS",
    "GRAPHICS",
    "CONTROLLER_LABELS",
    "PLANT_KINDS",
    "LogSlider",
    "W1_SLIDER",
    "W4_SLIDER",
    "ControlValues",
    "TUNING_FIELDS",
    "config_from_controls",
    "format_weight",
    "snap_horizon_s",
]

# The view's choices: simulation speed against wall time, and the 3D view's graphics.
SPEEDS = ("0.05x", "0.1x", "0.25x", "0.5x", "1x", "2x", "4x")
GRAPHICS = ("auto", "full", "low")

CONTROLLER_LABELS = {label: kind for kind, label in CORE_LABELS.items()}  # label -> kind
# Every plant model the config allows, in its order.
PLANT_KINDS: tuple[str, ...] = typing.get_args(PlantConfig.model_fields["kind"].annotation)


@dataclass(frozen=True)
class LogSlider:
    """A slider over log10 of a weight; its lowest position stands for weight 0.

    Attributes
    ----------
    off_exponent, max_exponent, step : float
        Slider range and step, in decades. Positions above ``off_exponent`` map to
        ``10 ** position``.
    """

    off_exponent: float
    max_exponent: float
    step: float

    def value(self, position: float) -> float:
        """The weight at slider ``position``."""
        if position <= self.off_exponent + 1e-9:
            return 0.0
        return float(10.0 ** min(position, self.max_exponent))

    def position(self, value: float) -> float:
        """The slider position nearest to ``value`` (0 is the lowest position)."""
        if value <= 0.0:
            return self.off_exponent
        pos = round(math.log10(value) / self.step) * self.step
        return float(min(max(pos, self.off_exponent + self.step), self.max_exponent))

    @property
    def low(self) -> float:
        """The smallest weight above 0 that may be typed (``10 ** off_exponent``)."""
        return float(10.0**self.off_exponent)

    @property
    def high(self) -> float:
        """The largest weight (``10 ** max_exponent``)."""
        return float(10.0**self.max_exponent)

    def clamp(self, value: float) -> float:
        """``value`` itself when it is 0 or within ``low..high``, else the nearer end
        (a negative value gives 0)."""
        if value <= 0.0:
            return 0.0
        return min(max(value, self.low), self.high)


def format_weight(value: float) -> str:
    """A weight as a sheet writes it: ``0``, ``75``, ``0.5``, ``1e-5``, ``1e4``."""
    if value == 0.0 or 1e-3 <= abs(value) < 1e4:
        return f"{value:.6g}"
    mantissa, exponent = f"{value:.5e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


# W1 weighs energy (1/J) against W2-weighted squared error; the config allows 0..1, but
# from about 1e-3 up energy dominates and the load just holds still, so the slider
# stops at 1e-2.
W1_SLIDER = LogSlider(off_exponent=-8.0, max_exponent=-2.0, step=0.1)
# W4 is in N/J: 100 N/J weighs a 1 kJ shift like a 100 kN force error.
W4_SLIDER = LogSlider(off_exponent=-1.0, max_exponent=4.0, step=0.1)


@dataclass(frozen=True)
class ControlValues:
    """The dashboard's settings as the controls hold them (display units)."""

    controller: str = "PID+FSA"
    w1: float = 0.0
    delta_mm: float = 3.0
    sample_time_s: float = 0.1
    horizon_s: float = 0.5
    w4: float = 0.0
    plant: str = "ideal"
    trajectory: str = DEFAULT_TRAJECTORY


# What each controller's tuning is (the fields a preset of that controller sets).
TUNING_FIELDS: dict[str, tuple[str, ...]] = {
    "PID+FSA": ("w4",),
    "MPC1": ("w1", "sample_time_s", "horizon_s"),
    "MPC2": ("delta_mm", "sample_time_s", "horizon_s"),
}


def config_from_controls(values: ControlValues, base: SimulationConfig) -> SimulationConfig:
    """``base`` with the controller, plant and trajectory that ``values`` choose.

    Fields the dashboard does not show (gains, solver, system...) keep ``base``'s
    values. Raises pydantic's ``ValidationError`` naming the field when the
    combination is not allowed.
    """
    if values.controller not in CONTROLLER_LABELS:
        raise ValueError(
            f"controller: must be one of {list(CONTROLLER_LABELS)}, got {values.controller!r}"
        )
    if values.trajectory not in TRAJECTORY_PRESETS:
        raise ValueError(
            f"trajectory: must be one of {list(TRAJECTORY_PRESETS)}, got {values.trajectory!r}"
        )
    kind = CONTROLLER_LABELS[values.controller]
    keep = base.controller.model_dump() if base.controller.kind == kind else {}
    keep.pop("kind", None)
    controller: PidFsaConfig | Mpc1Config | Mpc2Config
    if kind == "pid":
        controller = PidFsaConfig(**{**keep, "w4": values.w4})
    else:
        # Live, a decision must come within its step: the solver gets T_s as its budget.
        mpc = {
            **keep,
            "sample_time_s": values.sample_time_s,
            "horizon_s": snap_horizon_s(values.horizon_s, values.sample_time_s),
            "time_budget_s": values.sample_time_s,
        }
        if kind == "mpc1":
            controller = Mpc1Config(**{**mpc, "w1": values.w1})
        else:
            controller = Mpc2Config(**{**mpc, "delta_m": values.delta_mm * 1e-3})
    plant = PlantConfig.model_validate(
        {
            "kind": values.plant,
            "step_s": base.plant.step_s if base.plant.kind == values.plant else None,
        }
    )
    return SimulationConfig.model_validate(
        {
            **base.model_dump(exclude={"controller", "plant", "trajectory"}),
            "controller": controller.model_dump(),
            "plant": plant.model_dump(),
            "trajectory": TRAJECTORY_PRESETS[values.trajectory].model_dump(),
        }
    )
