"""Unit factors between SI (used everywhere inside) and the units shown at the edges.

Multiply an SI value by a ``*_PER_*`` factor to show it, divide to read it back:
``x_m * MM_PER_M`` is millimetres, ``p_pa / BAR_PA`` is bar.
"""

BAR_PA = 1e5
MM_PER_M = 1e3
MS_PER_S = 1e3
W_PER_KW = 1e3
J_PER_KJ = 1e3
PA_PER_GPA = 1e9
L_PER_M3 = 1e3
