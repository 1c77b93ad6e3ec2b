"""The OpenFOAM mesh moves exactly as workbench.motion says (points written by moveDynamicMesh).

Sway goes through oscillatingLinearMotion, roll and tables through tabulated6DoFMotion with the
table the workbench writes; a table that does not start at rest starts the mesh at its t = 0 pose.
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.model.case import load_case
from workbench.solvers.foam.readback import time_directory
from workbench.solvers.foam.foamfile import read_foam_list
from workbench.solvers.foam.solver import mesh_motion_check

from helpers import ROLL, SWAY, make_case, table_case

pytestmark = pytest.mark.openfoam

TIMES = [0.1, 0.37, 0.5]


@pytest.mark.parametrize("motion", [SWAY, ROLL], ids=["sway", "roll"])
def test_mesh_follows_motion_module(tmp_path, motion):
    case = make_case(motion)
    errors = mesh_motion_check(case, tmp_path / "foam", TIMES)
    assert set(errors) == set(TIMES)
    assert max(errors.values()) < 1e-6, errors


def test_table_with_translation_not_starting_at_rest(tmp_path):
    case = table_case(tmp_path)
    errors = mesh_motion_check(case, tmp_path / "foam", [0.2, 0.9])
    assert max(errors.values()) < 1e-6, errors
    # the undisplaced mesh is the tank at t = 0: rotated 2 degrees and shifted 1 cm
    p0 = read_foam_list(tmp_path / "foam" / "constant" / "polyMesh" / "points", "vector")
    c, s = np.cos(np.radians(2.0)), np.sin(np.radians(2.0))
    assert p0[:, 0].min() == pytest.approx(0.3 + 0.01 - 0.3 * c - 0.4 * s, abs=1e-9)  # top-left corner
    assert p0[:, 1].max() == pytest.approx(0.1 + 0.7 * s + 0.4 * c, abs=1e-9)  # top-right corner


def test_spheric10_table_and_roll_sign(tmp_path):
    case = load_case("spheric10")
    errors = mesh_motion_check(case, tmp_path / "foam", [0.5, 1.0])
    assert max(errors.values()) < 1e-6, errors
    # a positive roll angle turns the tank counter-clockwise: the left wall goes down
    from workbench.model.motion import TankMotion

    tm = TankMotion.from_case(case)
    theta = float(tm.angle(1.0))
    pts = read_foam_list(time_directory(tmp_path / "foam", 1.0) / "polyMesh" / "points", "vector")
    p0 = read_foam_list(tmp_path / "foam" / "constant" / "polyMesh" / "points", "vector")
    top_left = np.argmin(np.hypot(p0[:, 0], p0[:, 1] - case.tank.height))
    assert np.sign(case.tank.height - pts[top_left, 1]) == np.sign(theta) != 0
