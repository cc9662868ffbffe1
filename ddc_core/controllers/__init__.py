"""Controllers: PID+FSA, MPC1 and MPC2, all behind one step interface."""

from .base import Controller, ControlSetup, Reference
from .mpc import Mpc
from .pid import PidFsa

__all__ = ["Controller", "ControlSetup", "Mpc", "PidFsa", "Reference"]
