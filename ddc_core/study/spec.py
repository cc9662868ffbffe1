"""The study file: draws, distributions of the varied fields, controllers.

Draw ``i`` of a study seeded ``s`` takes its values from ``numpy.random.default_rng([s,
i, 0])`` (one value per parameter, in the file's order) and its sensor noise seed from
``[s, i, 1]``: a draw depends on nothing but the file and its number, so the executor,
the number of workers and the order runs finish in change no number.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..config import ControllerConfig, SimulationConfig, SystemOverrides

__all__ = [
    "Uniform",
    "Normal",
    "StudySpec",
    "load_spec",
    "DEFAULT_CONTROLLERS",
    "MAX_DRAWS",
]

MAX_DRAWS = 100_000

#: The paper's starred Table 3 rows (T_H = 0.5 s, T_s = 0.1 s): PID+FSA with W4 = 75 N/J,
#: MPC1 with W1 = 1e-5, MPC2 with delta = 3 mm.
DEFAULT_CONTROLLERS: dict[str, dict[str, Any]] = {
    "PID+FSA": {"kind": "pid", "w4": 75.0},
    "MPC1": {"kind": "mpc1", "w1": 1e-5},
    "MPC2": {"kind": "mpc2", "delta_m": 3e-3},
}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Uniform(_Model):
    """Uniform on [low, high]."""

    kind: Literal["uniform"] = "uniform"
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Uniform:
        if not self.low <= self.high:
            raise ValueError(f"high: must be at least low ({self.low}), got {self.high}")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        """One value."""
        return float(rng.uniform(self.low, self.high))


class Normal(_Model):
    """Normal with ``mean`` and ``std``, clipped to [low, high] where given."""

    kind: Literal["normal"] = "normal"
    mean: float
    std: float = Field(ge=0)
    low: float | None = None
    high: float | None = None

    def draw(self, rng: np.random.Generator) -> float:
        """One value."""
        value = float(rng.normal(self.mean, self.std))
        lo = -np.inf if self.low is None else self.low
        hi = np.inf if self.high is None else self.high
        return float(min(max(value, lo), hi))


Distribution = Annotated[Uniform | Normal, Field(discriminator="kind")]


class StudySpec(_Model):
    """A paired Monte Carlo study.

    ``parameters`` maps dotted fields of :class:`SimulationConfig` (``truth.mass_kg``,
    ``sensor.position_noise_m``, ``fault.from_s``) to their distribution; every draw
    runs ``base`` with the drawn values once per controller of ``controllers``.
    """

    name: str = Field("study", min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.+-]+$")
    draws: int = Field(ge=1, le=MAX_DRAWS, description="Number of draws N.")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="Seed of the whole study.")
    base: SimulationConfig = Field(
        SimulationConfig.model_validate({"plant": {"kind": "hydraulic"}, "output_rate_hz": 100.0}),
        description="The run every draw starts from (its controller is replaced).",
    )
    parameters: dict[str, Distribution] = Field(default_factory=dict, max_length=50)
    controllers: dict[str, ControllerConfig] = Field(
        default_factory=lambda: dict(DEFAULT_CONTROLLERS),
        min_length=1,
        max_length=10,
        validate_default=True,
    )
    baseline: str = Field("PID+FSA", description="The controller the others are paired with.")
    band_m: float = Field(3e-3, gt=0, le=0.5, description="abs(e) beyond it is a violation.")

    @model_validator(mode="after")
    def _check(self) -> StudySpec:
        if self.baseline not in self.controllers:
            raise ValueError(
                f"baseline: must be one of the controllers ({', '.join(self.controllers)}), "
                f"got {self.baseline!r}"
            )
        for path in self.parameters:
            if path.split(".")[0] == "controller":
                raise ValueError(f"parameters.{path}: controllers are set in 'controllers'")
        for label in self.controllers:
            self.config(0, label)  # every path exists and every value of draw 0 is valid
        return self

    @property
    def run_count(self) -> int:
        """Draws times controllers."""
        return self.draws * len(self.controllers)

    def values(self, draw: int) -> dict[str, float]:
        """The drawn value of every parameter of draw ``draw``."""
        rng = np.random.default_rng([self.seed, draw, 0])
        return {path: dist.draw(rng) for path, dist in self.parameters.items()}

    def noise_seed(self, draw: int) -> int:
        """The sensor noise seed of draw ``draw``, shared by all its controllers."""
        return int(np.random.default_rng([self.seed, draw, 1]).integers(2**62))

    def config(self, draw: int, controller: str) -> SimulationConfig:
        """The run of ``controller`` in draw ``draw``.

        Raises
        ------
        ValueError
            Naming the parameter when its path does not exist or its value is refused.
        """
        data = self.base.model_dump(mode="json")
        data["controller"] = self.controllers[controller].model_dump(mode="json")
        data["sensor"]["seed"] = self.noise_seed(draw)
        values = self.values(draw)
        for path, value in values.items():
            _set_path(data, path, value)
        try:
            return SimulationConfig.model_validate(data)
        except ValidationError as exc:
            error = exc.errors()[0]
            where = ".".join(str(p) for p in error["loc"])
            raise ValueError(
                f"parameters: draw {draw} ({values}) is refused: {where} {error['msg']}"
            ) from None

    def sweep_base(self) -> SimulationConfig:
        """``base`` with an empty ``truth`` where truth fields are varied, so that every
        path of :meth:`overrides` exists in it (for a server's sweep of points)."""
        if self.base.truth is None and any(p.startswith("truth.") for p in self.parameters):
            return self.base.model_copy(update={"truth": SystemOverrides()})
        return self.base

    def overrides(self, draw: int, controller: str) -> dict[str, Any]:
        """Dotted-path overrides that make :meth:`sweep_base` into ``config(draw, controller)``."""
        ctrl = self.controllers[controller].model_dump(mode="json")
        return {
            **{f"controller.{k}": v for k, v in ctrl.items()},
            "sensor.seed": self.noise_seed(draw),
            **self.values(draw),
        }


def _set_path(data: dict, path: str, value: float) -> None:
    """Set the dotted ``path`` in ``data``, making sections that are None (truth, fault)."""
    *parents, leaf = path.split(".")
    node = data
    for part in parents:
        if node.get(part) is None:
            if part not in node:
                raise ValueError(f"parameters.{path}: no such field")
            node[part] = {}
        node = node[part]
        if not isinstance(node, dict):
            raise ValueError(f"parameters.{path}: no such field")
    node[leaf] = value


def load_spec(path: Path) -> StudySpec:
    """Read a study file (``.toml`` or ``.json``).

    Raises
    ------
    ValueError
        With the file name and pydantic's message naming the field.
    """
    text = Path(path).read_text()
    data = tomllib.loads(text) if str(path).endswith(".toml") else json.loads(text)
    try:
        return StudySpec.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"{path}: {exc}") from None
