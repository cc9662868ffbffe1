"""ddc_core: energy-optimal control of a Discrete Displacement Cylinder drive.

The plant (ideal force and full hydraulic model), loss models, trajectories, PID+FSA,
MPC1 and MPC2 with exact and DE solvers, the simulation loop, metrics, sweeps and the
paper's reproduction.
"""

from importlib import metadata as _metadata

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
from .levels import ForceLevels
from .metrics import Metrics
from .plants import Plant, PlantState
from .results import SimulationResult
from .simulation import build_controller, simulate
from .trajectory import Trajectory

__all__ = [
    "Controller", "ForceLevels", "Metrics", "Mpc", "Mpc1Config", "Mpc2Config", "PidFsa",
    "PidFsaConfig", "Plant", "PlantConfig", "PlantState", "SimulationConfig",
    "SimulationResult", "SystemConfig", "Trajectory", "TrajectoryConfig",
    "TrajectorySegment", "build_controller", "simulate",
]

try:  # the version is set once, in pyproject.toml
    __version__ = _metadata.version("ddc")
except _metadata.PackageNotFoundError:  # run from a source tree that is not installed
    __version__ = "0+unknown"
