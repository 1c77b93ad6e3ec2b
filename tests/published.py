"""Published measurements the physics tests compare with (each with its source).

Only data taken from a cited publication belongs here; nothing is fitted to our solvers.
"""

from __future__ import annotations

import numpy as np

# Martin & Moyce (1952), "An experimental study of the collapse of liquid columns on a rigid
# horizontal plane", Phil. Trans. R. Soc. A 244, 312-324, Fig. 3, column with n^2 = 2 (height =
# 2 x width a), a = 2.25 in: surge-front position Z = z / a against T = t sqrt(2 g / a), as digitised
# in the PySPH project's dam-break example data (pysph/examples/db_exp_data.py, mm_data_2), rounded
# to two decimals. Only the points before the front reaches x = 4 a (the far wall of the test tanks).
MARTIN_MOYCE_N2_2 = np.array([[0.83, 1.22], [1.22, 1.47], [2.00, 2.29], [2.55, 3.00]])
