"""Validated configuration models: the system, plant, controller, trajectory and run.

These pydantic models are the single request schema of the library, the CLI and the
job API. Every quantity is SI; the unit is part of the field name where it could be
doubted. Defaults are the paper's Tab. 1 and Tab. 2 where it gives them, else the
assumptions of docs/model.md (each with its reason).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ddc_core.units import BAR_PA

from .config_mismatch import SensorConfig, SystemOverrides, ValveFault, check_mismatch, is_multiple

__all__ = [
    "SystemConfig",
    "PlantConfig",
    "PidFsaConfig",
    "Mpc1Config",
    "Mpc2Config",
    "ControllerConfig",
    "TrajectorySegment",
    "TrajectoryConfig",
    "SimulationConfig",
    "SystemOverrides",
    "SensorConfig",
    "ValveFault",
    "MAX_DURATION_S",
    "MAX_HORIZON_STEPS",
    "BAR_PA",
    "CONTROLLER_LABELS",
    "snap_horizon_s",
    "DEFAULT_TAU_F_S",
]

MAX_DURATION_S = 600.0
MAX_HORIZON_STEPS = 50
_BAR = BAR_PA
# Eq. 20's tau_f (the paper gives none): close to the 63 % time (8.2 ms) of a 160 bar
# step of chamber 1 on the hydraulic plant with the default valve and volumes.
DEFAULT_TAU_F_S = 0.008
#: Display name of each controller kind.
CONTROLLER_LABELS = {"mpc1": "MPC1", "mpc2": "MPC2", "pid": "PID+FSA"}


def snap_horizon_s(horizon_s: float, sample_time_s: float) -> float:
    """The nearest horizon that is 1..MAX_HORIZON_STEPS whole controller steps."""
    steps = min(max(round(horizon_s / sample_time_s), 1), MAX_HORIZON_STEPS)
    return round(steps * sample_time_s, 6)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SystemConfig(_Model):
    """The load and the discrete displacement cylinder (docs/model.md, section 2)."""

    mass_kg: float = Field(660e3, gt=0, le=1e9, description="Load mass M.")
    damping_ns_per_m: float = Field(215e3, ge=0, le=1e10, description="Load damping B.")
    stiffness_n_per_m: float = Field(2513e3, gt=0, le=1e11, description="Load stiffness K.")
    chamber_areas_m2: list[Annotated[float, Field(gt=0, le=10.0)]] = Field(
        [235e-4, 122e-4, 87e-4],
        min_length=1,
        max_length=6,
        description="Piston area of each chamber.",
    )
    chamber_directions: list[Literal[1, -1]] = Field(
        [1, -1, -1], description="+1 where the chamber pushes +x, -1 where it pushes -x."
    )
    line_pressures_pa: list[Annotated[float, Field(ge=0, le=1e8)]] = Field(
        [20 * _BAR, 100 * _BAR, 180 * _BAR],
        min_length=2,
        max_length=6,
        description="Constant supply line pressures, ascending.",
    )
    bulk_modulus_pa: float = Field(1.0e9, gt=1e6, le=1e11, description="Effective bulk modulus.")
    dead_volume_m3: float = Field(2.0e-3, gt=0, le=10.0, description="Vd in every chamber.")
    half_length_m: float = Field(0.30, gt=0, le=100.0, description="L0: chamber length at x = 0.")
    stroke_limit_m: float = Field(0.25, gt=0, le=100.0, description="Allowed abs(x).")
    valve_kv: float = Field(
        3.536e-6,
        gt=0,
        le=1.0,
        description="Orifice coefficient in m^3/(s sqrt(Pa)); 150 L/min at 5 bar.",
    )
    laminar_transition_pa: float = Field(
        1.0 * _BAR,
        gt=0,
        le=50 * _BAR,
        description="Pressure drop below which the orifice law turns laminar.",
    )
    valve_switch_time_s: float = Field(
        0.0, ge=0, le=0.1, description="Valve opening/closing ramp; 0 is instantaneous."
    )

    @model_validator(mode="after")
    def _check_shapes(self) -> SystemConfig:
        if len(self.chamber_directions) != len(self.chamber_areas_m2):
            raise ValueError(
                f"chamber_directions: needs one entry per chamber "
                f"({len(self.chamber_areas_m2)}), got {len(self.chamber_directions)}"
            )
        pressures = self.line_pressures_pa
        if any(b <= a for a, b in zip(pressures, pressures[1:], strict=False)):
            raise ValueError(f"line_pressures_pa: must be strictly ascending, got {pressures}")
        if self.stroke_limit_m >= self.half_length_m:
            raise ValueError(
                f"stroke_limit_m: must be below half_length_m ({self.half_length_m} m), "
                f"got {self.stroke_limit_m}"
            )
        if len(pressures) ** len(self.chamber_areas_m2) > 4096:
            raise ValueError("chamber_areas_m2: lines ** chambers must be at most 4096 levels")
        return self

    @property
    def level_count(self) -> int:
        """Number of discrete force levels, lines ** chambers."""
        return len(self.line_pressures_pa) ** len(self.chamber_areas_m2)


class PlantConfig(_Model):
    """Which plant model the controller drives, and its integration step."""

    kind: Literal["ideal", "hydraulic", "lag"] = Field(
        "ideal",
        description="ideal: the level's force acts at once; hydraulic: eq. 1-4; "
        "lag: the level's force through the first-order lag of eq. 20.",
    )
    step_s: float | None = Field(
        None,
        gt=0,
        le=0.01,
        description="Integration step; default 1 ms (ideal, lag) or 0.2 ms (hydraulic).",
    )
    tau_f_s: float = Field(
        DEFAULT_TAU_F_S,
        gt=0,
        le=1.0,
        description="Force lag time constant tau_f of eq. 20 (lag plant only).",
    )

    @property
    def resolved_step_s(self) -> float:
        """The integration step in seconds, with the per-kind default filled in."""
        if self.step_s is not None:
            return self.step_s
        return 2e-4 if self.kind == "hydraulic" else 1e-3


class PidFsaConfig(_Model):
    """PID (eq. 19, Tab. 2) with the force shifting algorithm (eq. 21)."""

    kind: Literal["pid"] = "pid"
    #: Fields a running controller takes through ``update`` (any other change rebuilds it).
    live_fields: ClassVar[frozenset[str]] = frozenset({"w4"})
    kc: float = Field(40e6, gt=0, le=1e12, description="Overall gain Kc in N/m.")
    kp: float = Field(1.0, ge=0, le=1e3, description="Proportional factor Kp.")
    ki: float = Field(1.0, ge=0, le=1e3, description="Integral factor Ki in 1/s.")
    kd: float = Field(0.5, ge=0, le=1e3, description="Derivative factor Kd in s.")
    tau_d_s: float = Field(0.064, gt=0, le=10.0, description="Derivative filter time tau_d.")
    w4: float = Field(0.0, ge=0, le=1e6, description="FSA weight on shift loss in N/J.")
    sample_time_s: float = Field(1e-3, gt=0, le=0.1, description="PID sample time.")
    fsa_period_s: float = Field(0.05, gt=0, le=1.0, description="FSA level update period.")

    @model_validator(mode="after")
    def _check_periods(self) -> PidFsaConfig:
        if not is_multiple(self.fsa_period_s, self.sample_time_s):
            raise ValueError(
                f"fsa_period_s: must be a whole multiple of sample_time_s "
                f"({self.sample_time_s} s), got {self.fsa_period_s}"
            )
        return self


class _MpcBase(_Model):
    sample_time_s: float = Field(0.1, gt=0, le=1.0, description="MPC step T_s.")
    horizon_s: float = Field(0.5, gt=0, le=30.0, description="Prediction horizon T_H.")
    solver: Literal["exact", "de"] = Field("exact", description="Integer solver.")
    node_budget: int | None = Field(
        None, ge=1, le=10**9, description="Exact solver: stop after this many nodes."
    )
    time_budget_s: float | None = Field(
        None,
        gt=0,
        le=60.0,
        description="Anytime mode: wall time per controller step in s (None: exact); the "
        "solver returns its best sequence and a proven lower bound by then.",
    )
    de_maxiter: int = Field(60, ge=1, le=10000, description="DE generations.")
    de_popsize: int = Field(15, ge=2, le=1000, description="DE population factor.")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="DE random seed.")

    @model_validator(mode="after")
    def _check_horizon(self):
        steps = self.horizon_s / self.sample_time_s
        if not is_multiple(self.horizon_s, self.sample_time_s):
            raise ValueError(
                f"horizon_s: must be a whole multiple of sample_time_s "
                f"({self.sample_time_s} s), got {self.horizon_s}"
            )
        if round(steps) > MAX_HORIZON_STEPS:
            raise ValueError(
                f"horizon_s: horizon_s / sample_time_s must be 1..{MAX_HORIZON_STEPS} steps, "
                f"got {round(steps)}"
            )
        return self

    @property
    def horizon_steps(self) -> int:
        """N = T_H / T_s."""
        return int(round(self.horizon_s / self.sample_time_s))


class Mpc1Config(_MpcBase):
    """MPC1, eq. 5 and 7: weighted energy plus tracking."""

    kind: Literal["mpc1"] = "mpc1"
    live_fields: ClassVar[frozenset[str]] = frozenset({"w1", "w2"})
    w1: float = Field(0.0, ge=0, le=1.0, description="Weight on energy loss (1/J scale).")
    w2: float = Field(
        1e2,
        ge=0,
        le=1e12,
        description="Weight W2 on e^2 against edot^2 (weight 1), in 1/s^2; see docs/mpc.md.",
    )


class Mpc2Config(_MpcBase):
    """MPC2, eq. 6 and 8: energy subject to abs(e) < delta."""

    kind: Literal["mpc2"] = "mpc2"
    live_fields: ClassVar[frozenset[str]] = frozenset({"delta_m"})
    delta_m: float = Field(3e-3, gt=0, le=0.5, description="Tracking bound delta.")


ControllerConfig = Annotated[PidFsaConfig | Mpc1Config | Mpc2Config, Field(discriminator="kind")]


class TrajectorySegment(_Model):
    """A hold (target equal to the previous position) or a 5th-order move (eq. 22-23)."""

    duration_s: float = Field(gt=0, le=MAX_DURATION_S)
    target_m: float = Field(ge=-100.0, le=100.0)


DEFAULT_SEGMENTS = [
    (2, 0.0),
    (4, 0.10),
    (4, 0.10),
    (5, -0.08),
    (4, -0.08),
    (3, 0.03),
    (4, 0.03),
    (2, -0.03),
    (4, -0.03),
    (3, 0.0),
    (3, 0.0),
]


_DEFAULT_CHAIN = tuple(TrajectorySegment(duration_s=d, target_m=x) for d, x in DEFAULT_SEGMENTS)


class TrajectoryConfig(_Model):
    """The position reference: moves and holds, or (t, x) samples."""

    start_m: float = Field(0.0, ge=-100.0, le=100.0, description="Position at t = 0.")
    segments: list[TrajectorySegment] | None = Field(
        None,
        max_length=10000,
        description="Moves and holds; default the 38 s chain of docs/model.md.",
    )
    samples: list[tuple[float, float]] | None = Field(
        None, max_length=200000, description="(t_s, x_m) samples, t ascending from 0."
    )
    max_velocity_m_s: float = Field(0.5, gt=0, le=10.0, description="Sanity bound on speed.")

    @model_validator(mode="after")
    def _check_source(self) -> TrajectoryConfig:
        if self.segments is not None and self.samples is not None:
            raise ValueError("samples: give segments or samples, not both")
        if self.samples is not None:
            times = [t for t, _ in self.samples]
            if len(times) < 2 or times[0] != 0.0:
                raise ValueError("samples: need at least 2 samples starting at t = 0")
            if any(not (b > a) for a, b in zip(times, times[1:], strict=False)):
                raise ValueError("samples: times must be strictly ascending")
            if any(not math.isfinite(x) for _, x in self.samples):
                raise ValueError("samples: positions must be finite")
        return self

    def resolved_segments(self) -> list[TrajectorySegment]:
        """The segments, with the default 38 s chain filled in."""
        if self.segments is not None:
            return self.segments
        return list(_DEFAULT_CHAIN)


class SimulationConfig(_Model):
    """One closed-loop run: system, plant, controller, trajectory and output options."""

    system: SystemConfig = SystemConfig()
    plant: PlantConfig = PlantConfig()
    controller: ControllerConfig = PidFsaConfig()
    trajectory: TrajectoryConfig = TrajectoryConfig()
    duration_s: float | None = Field(
        None, gt=0, le=MAX_DURATION_S, description="Run length; default the trajectory's."
    )
    output_rate_hz: float = Field(100.0, gt=0, le=1000.0, description="Time series rate.")
    initial_level: int | None = Field(
        None, ge=1, description="Level at t = 0; default the one of least abs(force)."
    )
    truth: SystemOverrides | None = Field(
        None, description="The plant's own system fields; None: the controller's model is exact."
    )
    sensor: SensorConfig = SensorConfig()
    fault: ValveFault | None = None

    @field_validator("duration_s")
    @classmethod
    def _finite(cls, value):
        if value is not None and not math.isfinite(value):
            raise ValueError("duration_s: must be finite")
        return value

    @model_validator(mode="after")
    def _check_run(self) -> SimulationConfig:
        step = self.plant.resolved_step_s
        ctrl = self.controller
        if not is_multiple(ctrl.sample_time_s, step):
            raise ValueError(
                f"controller.sample_time_s: must be a whole multiple of the plant step "
                f"({step} s), got {ctrl.sample_time_s}"
            )
        if not is_multiple(1.0 / self.output_rate_hz, step):
            raise ValueError(
                f"output_rate_hz: 1/output_rate_hz must be a whole multiple of the plant "
                f"step ({step} s), got {self.output_rate_hz}"
            )
        if self.duration_s is not None and self.duration_s < step:
            raise ValueError(
                f"duration_s: must be at least one plant step ({step} s), got {self.duration_s}"
            )
        self._check_trajectory()
        check_mismatch(self)
        if self.initial_level is not None and self.initial_level > self.system.level_count:
            raise ValueError(
                f"initial_level: must be 1..{self.system.level_count}, got {self.initial_level}"
            )
        return self

    @property
    def plant_system(self) -> SystemConfig:
        """The system the plant runs: ``system`` with the ``truth`` fields replaced."""
        if self.truth is None:
            return self.system
        fields = self.truth.model_dump(exclude_none=True)
        return SystemConfig.model_validate({**self.system.model_dump(), **fields})

    @property
    def sensed(self) -> bool:
        """Whether the controllers read a position sensor: an active one, or an ideal one
        under a ``truth`` (so that the fused PID+FSA decides on its own model)."""
        return self.sensor.active or self.truth is not None

    def _check_trajectory(self) -> None:
        traj, limit = self.trajectory, self.system.stroke_limit_m
        if traj.samples is not None:
            points = traj.samples
            length = points[-1][0]
            speeds = [
                abs(x1 - x0) / (t1 - t0)
                for (t0, x0), (t1, x1) in zip(points, points[1:], strict=False)
            ]
            positions = [x for _, x in points]
        else:
            segments = traj.resolved_segments()
            length = sum(s.duration_s for s in segments)
            positions = [traj.start_m] + [s.target_m for s in segments]
            # A quintic rest-to-rest move peaks at 15/8 of its mean speed.
            speeds = [
                1.875 * abs(s.target_m - x0) / s.duration_s
                for s, x0 in zip(segments, positions, strict=False)
            ]
        if length > MAX_DURATION_S:
            raise ValueError(
                f"trajectory: lasts {length:g} s, more than the allowed {MAX_DURATION_S:g} s"
            )
        worst = max(positions, key=abs)
        if abs(worst) > limit:
            raise ValueError(
                f"trajectory: position {worst:g} m leaves the stroke (abs(x) <= {limit:g} m)"
            )
        fastest = max(speeds, default=0.0)
        if fastest > traj.max_velocity_m_s:
            raise ValueError(
                f"trajectory: speed {fastest:.3g} m/s exceeds max_velocity_m_s "
                f"({traj.max_velocity_m_s:g} m/s)"
            )
