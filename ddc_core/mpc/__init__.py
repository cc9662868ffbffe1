"""MPC1 and MPC2 of the paper (eq. 5-17): prediction model, step problem, solvers.

* :class:`MpcModel`: prediction model and weights of one controller configuration.
* :class:`MpcProblem`: one step's integer problem; ``evaluate`` any batch of level
  sequences, ``brute_force``, ``solve_exact`` (branch and bound, proven optimal) and
  ``solve_de`` (the paper's differential evolution).
"""

from .exact import VIOLATION_TIE_M
from .model import MpcModel
from .problem import MpcProblem, SolveResult

__all__ = ["MpcModel", "MpcProblem", "SolveResult", "VIOLATION_TIE_M"]
