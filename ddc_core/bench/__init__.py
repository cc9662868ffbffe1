"""Benchmarks that drive the solver in closed loops: ``ddc bench`` and ``benchmarks/solver.py``.

They sit above :mod:`ddc_core.mpc` (the solver, a leaf that knows no controller and no
simulation) and :mod:`ddc_core.simulation`: :mod:`.solver` times the exact solver in
closed loop against DE and enumeration, :mod:`.realtime` the cold problems, the N = 50
closed loop and SCIP side by side.
"""
