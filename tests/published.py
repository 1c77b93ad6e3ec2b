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

#: relative band around MARTIN_MOYCE_N2_2 that every solver's surge front must stay in. Computed
#: fronts are known to lead Martin & Moyce's, whose column was released by a gate that took time to
#: open, on a real (not free-slip) floor: measured on this machine, the level set and interFoam at
#: a / 30 and the present MPS at a / 40 agree with each other to 0.03 a and lead the measured front
#: by 13-20 %. A wrong gravity, a stuck, leaking or exploding front is far outside this band.
MARTIN_MOYCE_FRONT_TOLERANCE = 0.20

#: column width a (m) of the dam-break set-up below: Koshizuka & Oka's (1996) scale of Martin &
#: Moyce's n^2 = 2 column (height 2 a) in a tank 4 a wide
DAM_BREAK_WIDTH = 0.146

_DAM_BREAK_CASE = """
name = "dam_break_martin_moyce"
description = "water column a x 2a (a = 0.146 m) collapsing in a 4a wide tank (Koshizuka & Oka 1996); Martin & Moyce n^2 = 2"
[tank]
length = 0.584
height = 0.35
[fluid]
density = 1000.0
kinematic_viscosity = 1.0e-6
[[water.box]]
x = [0.0, 0.146]
y = [0.0, 0.292]
[motion]
type = "none"
[[probes]]
name = "far_wall"
x = 0.584
y = 0.01
[[probes]]
name = "column_foot"
x = 0.0
y = 0.01
[run]
end_time = {end_time}
probe_interval = 0.001
snapshot_times = [{snapshots}]
"""


def martin_moyce_times(gravity: float = 9.81) -> list[float]:
    """The measured instants T of MARTIN_MOYCE_N2_2 in seconds for the column above (t = T / sqrt(2 g / a))."""
    scale = np.sqrt(2 * gravity / DAM_BREAK_WIDTH)
    return [round(float(T / scale), 4) for T in MARTIN_MOYCE_N2_2[:, 0]]


def write_dam_break_case(path, end_time: float | None = None):
    """Write the dam-break case file with snapshots at the measured instants; returns (path, times).
    ``end_time`` defaults to 10 ms after the last one."""
    times = martin_moyce_times()
    end = round(times[-1] + 0.01, 4) if end_time is None else end_time
    path.write_text(_DAM_BREAK_CASE.format(end_time=end, snapshots=", ".join(str(t) for t in times)))
    return path, times
