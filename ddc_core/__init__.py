"""ddc_core: energy-optimal control of a Discrete Displacement Cylinder drive.

The plant (ideal force and full hydraulic model), loss models, trajectories, PID+FSA,
MPC1 and MPC2 with exact and DE solvers, the simulation loop, metrics, sweeps and the
paper's reproduction.

The names below load on first use (module ``__getattr__``), so that importing
``ddc_core.config`` or ``ddc_core.errors`` does not import numba, scipy or matplotlib.
"""

from __future__ import annotations

from importlib import import_module
from importlib import metadata as _metadata
from typing import TYPE_CHECKING, Any

__all__ = [
    "ClosedLoop",
    "Controller",
    "ForceLevels",
    "Metrics",
    "Mpc",
    "Mpc1Config",
    "Mpc2Config",
    "PidFsa",
    "PidFsaConfig",
    "Plant",
    "PlantConfig",
    "PlantState",
    "RunStatus",
    "SimulationConfig",
    "SimulationResult",
    "SystemConfig",
    "TimeSeries",
    "Trajectory",
    "TrajectoryConfig",
    "TrajectorySegment",
    "build_controller",
    "simulate",
]
try:  # the version is set once, in pyproject.toml
    __version__ = _metadata.version("ddc")
except _metadata.PackageNotFoundError:  # run from a source tree that is not installed
    __version__ = "0+unknown"

# Public name -> the submodule that defines it.
_HOME = {
    **dict.fromkeys(
        [
            "Mpc1Config",
            "Mpc2Config",
            "PidFsaConfig",
            "PlantConfig",
            "SimulationConfig",
            "SystemConfig",
            "TrajectoryConfig",
            "TrajectorySegment",
        ],
        ".config",
    ),
    **dict.fromkeys(["Controller", "Mpc", "PidFsa"], ".controllers"),
    "ForceLevels": ".levels",
    "Metrics": ".metrics",
    "Plant": ".plants",
    "PlantState": ".plants",
    "SimulationResult": ".results",
    "TimeSeries": ".results",
    "ClosedLoop": ".engine",
    "RunStatus": ".status",
    "build_controller": ".simulation",
    "simulate": ".simulation",
    "Trajectory": ".trajectory",
}

if TYPE_CHECKING:
    from .config import (
        Mpc1Config,
        Mpc2Config,
        PidFsaConfig,
        PlantConfig,
        SimulationConfig,
        SystemConfig,
        TrajectoryConfig,
        TrajectorySegment,
    )
    from .controllers import Controller, Mpc, PidFsa
    from .engine import ClosedLoop
    from .levels import ForceLevels
    from .metrics import Metrics
    from .plants import Plant, PlantState
    from .results import SimulationResult, TimeSeries
    from .simulation import build_controller, simulate
    from .status import RunStatus
    from .trajectory import Trajectory


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'ddc_core' has no attribute {name!r}")
    value = getattr(import_module(home, __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
