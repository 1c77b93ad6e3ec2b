"""Dam break (collapse of a water column) with the grid solvers against Martin & Moyce (1952).

The surge front is read from the free-surface snapshots every solver writes
(``snapshots/surface_t*.csv``, tank frame): the largest x of the surface polylines, which before the
front reaches the far wall is the tip of the surge along the floor. The MPS version of this test
(particles, Koshizuka & Oka's geometry) is in test_mps_physics.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from published import MARTIN_MOYCE_N2_2
from workbench.case import load_case
from workbench.runner import run_case
from workbench.snapshots import read_surface, surface_stem

A = 0.146  # column width (m); height 2 a, tank 4 a wide: Koshizuka & Oka (1996)

DAM_BREAK = """
name = "dam_break_martin_moyce"
description = "water column a x 2a (a = 0.146 m) collapsing in a 4a wide tank; Martin & Moyce n^2 = 2"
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
end_time = END
probe_interval = 0.001
snapshot_times = [SNAPS]
"""


def _front(run_path, t: float) -> float:
    _, lines = read_surface(run_path / "snapshots" / f"{surface_stem(t)}.csv")
    return max(float(np.max(line[:, 0])) for line in lines if len(line))


@pytest.mark.parametrize("solver, resolution", [
    ("levelset", A / 30),
    pytest.param("openfoam", A / 30, marks=pytest.mark.openfoam),
], ids=["levelset", "openfoam"])
def test_surge_front_follows_martin_and_moyce(solver, resolution, runs_root, tmp_path):
    """Front position Z = z / a within 20 % of the measured value up to T = 2.55 (Z = 3).

    Why 20 %: computed fronts are known to lead Martin & Moyce's, which include the time the gate
    took to open and the friction of a real floor (free-slip here). Measured on this machine at
    a / 30: levelset Z = 1.40, 1.75, 2.64, 3.38 and interFoam 1.40, 1.74, 2.64, 3.39 against 1.22,
    1.47, 2.29, 3.00, i.e. 13-19 % ahead, the two codes within 0.01 a of each other. A wrong
    gravity, a stuck or a leaking front is far outside this band.
    """
    scale = math.sqrt(2 * 9.81 / A)
    times = [round(T / scale, 4) for T in MARTIN_MOYCE_N2_2[:, 0]]
    path = tmp_path / "dam.toml"
    path.write_text(DAM_BREAK.replace("SNAPS", ", ".join(str(t) for t in times))
                    .replace("END", str(round(times[-1] + 0.01, 4))))
    case = load_case(path)
    rec = run_case(case, solver, {"resolution": resolution}, runs_root=runs_root, show_progress=False).record
    assert rec.complete
    z = np.array([_front(rec.path, t) / A for t in times])
    measured = MARTIN_MOYCE_N2_2[:, 1]
    assert np.all(np.diff(z) > 0), z  # the front advances
    allowed = 0.20 * measured
    assert np.all(np.abs(z - measured) <= allowed), f"{solver}: Z = {np.round(z, 3)}, measured {measured}"
