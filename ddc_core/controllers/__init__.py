"""Controllers: PID+FSA, MPC1 and MPC2, all behind one step interface."""

from .base import Controller
from .pid import PidFsa

__all__ = ["Controller", "PidFsa"]
