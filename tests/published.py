"""Published measurements the physics tests compare with (each with its source).

Only data taken from a cited publication belongs here; nothing is fitted to our solvers.
"""

from __future__ import annotations

# The Martin & Moyce (1952) surge-front data, its release delay and the band every solver is held to
# live in the package, where the verification table uses them too (one source).
from workbench.verification.published import (DAM_BREAK_WIDTH, MARTIN_MOYCE_FRONT_TOLERANCE,  # noqa: E402,F401
                                              MARTIN_MOYCE_N2_2, MARTIN_MOYCE_RELEASE_DELAY_T, martin_moyce_times)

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


def write_dam_break_case(path, end_time: float | None = None):
    """Write the dam-break case file with snapshots at the measured instants less the release delay
    (:func:`martin_moyce_times`); returns (path, times). ``end_time`` defaults to 10 ms after the last one."""
    times = martin_moyce_times()
    end = round(times[-1] + 0.01, 4) if end_time is None else end_time
    path.write_text(_DAM_BREAK_CASE.format(end_time=end, snapshots=", ".join(str(t) for t in times)))
    return path, times
