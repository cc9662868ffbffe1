"""The paper's published numbers, typed in as reference data.

Source: "Energy Optimal Tracking Control with Discrete Fluid Power Systems using Model
Predictive Control", Table 3 (T_H = 0.5 s, T_s = 0.1 s). The column printed as ``e_rms``
is read as the mean squared error in mm^2 (a 12.75 mm rms cannot come with a 9.3 mm
maximum); ``E_used`` is printed in kW and is the mean used power P_used.
"""

from __future__ import annotations

__all__ = ["TABLE3", "PAPER_SOLVE_TIME_S"]

# (controller, W1, W4, delta_mm, P_used_kW, e_mse_mm2, e_max_mm, N_shift, starred)
TABLE3 = [
    ("mpc1", 0.0, None, None, 10.40, 0.22, 1.2, 201, False),
    ("mpc1", 1e-5, None, None, 1.22, 2.73, 3.8, 71, True),
    ("mpc1", 5e-5, None, None, 0.86, 12.75, 9.3, 42, False),
    ("mpc2", None, None, 1.0, 2.43, 0.35, 1.4, 138, False),
    ("mpc2", None, None, 3.0, 1.42, 2.69, 3.3, 73, True),
    ("mpc2", None, None, 5.0, 1.07, 7.67, 5.5, 52, False),
    ("pid", None, 0.0, None, 24.05, 2.62, 3.2, 496, False),
    ("pid", None, 75.0, None, 13.86, 2.84, 3.9, 439, True),
    ("pid", None, 180.0, None, 11.34, 3.78, 5.7, 411, False),
]

# Mean time per MPC step of the paper's differential evolution (Sec. 4).
PAPER_SOLVE_TIME_S = {"mpc1": 38.0, "mpc2": 327.0}
