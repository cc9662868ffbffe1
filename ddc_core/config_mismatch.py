"""What the plant and the sensor do that the controller's model does not know.

:class:`SystemOverrides` gives the plant ("the truth") its own system parameters while
the controller keeps the nominal ``SimulationConfig.system``; :class:`SensorConfig`
describes the position measurement the controllers see; :class:`ValveFault` sticks one
valve. Each is off by default and then changes no number of a run. The reasons for each
model are in docs/study.md.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

if TYPE_CHECKING:
    from .config import SimulationConfig

__all__ = [
    "SystemOverrides",
    "SensorConfig",
    "ValveFault",
    "SENSOR_PERIOD_S",
    "check_mismatch",
    "is_multiple",
]

#: The sensor samples the plant every record period of the engine, 1 ms.
SENSOR_PERIOD_S = 1e-3


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SystemOverrides(_Model):
    """System fields of the plant that differ from the controller's model (None: the same).

    The allowed ranges are those of :class:`~ddc_core.config.SystemConfig`; the merged
    system is checked as a whole, so an error names ``truth.<field>``.
    """

    mass_kg: float | None = Field(None, description="The plant's load mass M.")
    damping_ns_per_m: float | None = Field(None, description="The plant's load damping B.")
    stiffness_n_per_m: float | None = Field(None, description="The plant's load stiffness K.")
    bulk_modulus_pa: float | None = Field(None, description="The plant's bulk modulus.")
    dead_volume_m3: float | None = Field(None, description="The plant's dead volume Vd.")
    valve_kv: float | None = Field(None, description="The plant's orifice coefficient.")
    valve_switch_time_s: float | None = Field(None, description="The plant's valve ramp time.")
    line_pressures_pa: list[float] | None = Field(
        None, description="The plant's line pressures (as many lines as the model's)."
    )


class SensorConfig(_Model):
    """The position sensor and velocity estimate the controllers read (ideal by default).

    The sensor samples the true position every ``SENSOR_PERIOD_S``, adds Gaussian noise,
    rounds to the encoder resolution and, with ``velocity = "estimated"``, estimates the
    velocity by a first-order low-pass (cut-off ``velocity_cutoff_hz``) of the backward
    difference of successive measurements. A controller called at time t sees the sample
    taken at ``t - delay_s``.
    """

    position_noise_m: float = Field(
        0.0, ge=0, le=0.01, description="Standard deviation of the position noise."
    )
    position_resolution_m: float = Field(
        0.0, ge=0, le=0.01, description="Encoder resolution (quantisation step); 0: none."
    )
    velocity: Literal["plant", "estimated"] = Field(
        "plant", description="plant: the true velocity; estimated: filtered difference."
    )
    velocity_cutoff_hz: float = Field(
        50.0, gt=0, le=500.0, description="Cut-off of the velocity estimate's low-pass."
    )
    delay_s: float = Field(
        0.0, ge=0, le=0.5, description="Measurement delay, a whole number of sensor periods."
    )
    seed: int = Field(0, ge=0, le=2**63 - 1, description="Seed of the noise sequence.")

    @property
    def active(self) -> bool:
        """True when the controllers see anything but the plant's own state."""
        return (
            self.position_noise_m > 0
            or self.position_resolution_m > 0
            or self.velocity == "estimated"
            or self.delay_s > 0
        )


class ValveFault(_Model):
    """One valve stuck closed or open from ``from_s`` on.

    Stuck closed: its chamber cannot reach its line; a level that needs it keeps the
    chamber on its present line. Stuck open: its chamber stays on its line whatever is
    commanded (the driver closes the chamber's other valves, so no two lines short-circuit).
    """

    chamber: int = Field(ge=1, le=6, description="1-based chamber of the valve.")
    line: int = Field(ge=1, le=6, description="1-based supply line of the valve.")
    mode: Literal["closed", "open"] = Field(description="How the valve is stuck.")
    from_s: float = Field(0.0, ge=0, le=600.0, description="Time the fault starts.")
    known: bool = Field(
        False, description="The controller knows: it drops the levels the fault makes impossible."
    )


def check_mismatch(config: SimulationConfig) -> None:
    """Check ``truth``, ``sensor`` and ``fault`` against the rest of ``config``.

    Raises
    ------
    ValueError
        Naming the field (``truth.mass_kg``, ``sensor.delay_s``...) and what it allows.
    """
    try:
        truth = config.plant_system
    except ValidationError as exc:
        error = exc.errors()[0]
        where = ".".join(str(part) for part in error["loc"])
        text = error["msg"].removeprefix("Value error, ")
        raise ValueError(f"truth.{where}: {text}" if where else f"truth.{text}") from None
    lines = len(config.system.line_pressures_pa)
    if len(truth.line_pressures_pa) != lines:
        raise ValueError(f"truth.line_pressures_pa: needs {lines} lines, as the model")
    sensor, period = config.sensor, SENSOR_PERIOD_S
    if sensor.active and not is_multiple(config.controller.sample_time_s, period):
        raise ValueError(
            f"sensor: needs controller.sample_time_s a whole multiple of the sensor "
            f"period ({period} s), got {config.controller.sample_time_s}"
        )
    if sensor.active and not is_multiple(period, config.plant.resolved_step_s):
        raise ValueError(
            f"sensor: needs a plant step that divides the sensor period ({period} s), "
            f"got plant.step_s = {config.plant.resolved_step_s}"
        )
    if sensor.delay_s > 0 and not is_multiple(sensor.delay_s, period):
        raise ValueError(
            f"sensor.delay_s: must be a whole multiple of {period} s, got {sensor.delay_s}"
        )
    fault = config.fault
    if fault is not None:
        chambers, lines = len(config.system.chamber_areas_m2), lines
        if fault.chamber > chambers or fault.line > lines:
            raise ValueError(
                f"fault: chamber must be 1..{chambers} and line 1..{lines}, "
                f"got chamber {fault.chamber}, line {fault.line}"
            )


def is_multiple(value: float, step: float) -> bool:
    """True when ``value`` is a whole multiple (1, 2, ...) of ``step``, to rounding."""
    ratio = value / step
    return math.isfinite(ratio) and ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6
