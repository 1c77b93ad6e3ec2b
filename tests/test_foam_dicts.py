"""The rendered dictionaries parse with OpenFOAM's own parser (foamDictionary) and carry the case's values.

foamDictionary prints 6 significant digits, so values are compared to 5e-6 here; that the files
hold them at full precision is checked in test_foam_render.py.
"""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest

from workbench.solvers.foam.environment import openfoam_env
from workbench.solvers.foam.motion_tables import TABLE_FILE
from workbench.solvers.foam.render import render_case
from workbench.solvers.foam.solver import OpenFOAMSolver
from workbench.model.motion import TankMotion

from workbench.errors import InputError
from helpers import ROLL, SWAY, make_case, table_case

pytestmark = pytest.mark.openfoam

NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def entry(path, key: str) -> str:
    r = subprocess.run(["foamDictionary", str(path), "-entry", key, "-value"], env=openfoam_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, f"foamDictionary {path} -entry {key}: {r.stdout[-500:]} {r.stderr[-500:]}"
    return r.stdout.strip()


def numbers(text: str) -> np.ndarray:
    return np.array([float(x) for x in NUMBER.findall(text)])


def render(tmp_path, motion, frame="auto", **kw):
    case = make_case(motion, **kw)
    settings = OpenFOAMSolver().resolve_settings(case, {"resolution": 0.02, "max_courant": 0.4, "frame": frame})
    return case, render_case(case, settings, tmp_path, processes=2)


def acceleration_rows(path) -> np.ndarray:
    """tabulatedAccelerationSource's table as rows (t, ax, ay, az, Wx, Wy, Wz, dWx, dWy, dWz)."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("//")]
    rows = numbers("\n".join(lines[2:])).reshape(-1, 10)
    assert len(rows) == int(lines[0]) and lines[1] == "("
    return rows


def openfoam_body_force(row: np.ndarray, points: np.ndarray, g: np.ndarray) -> np.ndarray:
    """What v1912's tabulatedAccelerationSource adds per unit mass for fluid at rest in the mesh:
    (g - a) - dOmega/dt x r - Omega x (Omega x r), r from the mesh origin (written out here from
    its source, independently of the workbench's AccelerationTable)."""
    a, w, dw = row[1:3], row[6], row[9]
    zxr = np.stack([-points[:, 1], points[:, 0]], axis=-1)
    return g - a - dw * zxr + w**2 * points


def check_common(case, rc, d):
    # every rendered dictionary parses
    for rel in ("system/controlDict", "system/fvSchemes", "system/fvSolution", "system/blockMeshDict",
                "system/setFieldsDict", "system/decomposeParDict", "constant/transportProperties",
                "constant/dynamicMeshDict", "constant/g", "0/U", "0/p_rgh", "0/alpha.water"):
        assert entry(d / rel, "FoamFile/object") == rel.split("/")[1]
    assert float(entry(d / "system/controlDict", "endTime")) == case.run.end_time
    assert float(entry(d / "system/controlDict", "maxCo")) == 0.4
    assert float(entry(d / "system/controlDict", "maxAlphaCo")) == 0.5
    assert float(entry(d / "system/controlDict", "maxDeltaT")) == case.run.probe_interval
    assert np.allclose(numbers(entry(d / "constant/g", "value")), [0, -case.gravity, 0])
    assert float(entry(d / "constant/transportProperties", "water/rho")) == case.fluid.density
    assert float(entry(d / "constant/transportProperties", "water/nu")) == case.fluid.kinematic_viscosity
    assert float(entry(d / "constant/transportProperties", "air/rho")) == 1.0
    assert float(entry(d / "constant/transportProperties", "air/nu")) == 1.48e-5
    # the tank and its cells
    verts = numbers(entry(d / "system/blockMeshDict", "vertices")).reshape(-1, 3)
    assert np.allclose(verts[:, :2].max(axis=0), [case.tank.length, case.tank.height])
    blocks = numbers(entry(d / "system/blockMeshDict", "blocks"))
    assert list(blocks[8:11]) == [case.tank.length / 0.02, case.tank.height / 0.02, 1]
    boundary = entry(d / "system/blockMeshDict", "boundary")
    for side, kind in (("left", "wall"), ("right", "wall"), ("bottom", "wall"), ("top", "wall"),
                       ("front", "empty"), ("back", "empty")):
        assert re.search(rf"\b{side}\s*\{{\s*type\s+{kind}\s*;", boundary), (side, boundary)
    # the water: a full-width box up to the depth
    box = numbers(entry(d / "system/setFieldsDict", "regions"))
    assert np.allclose(box[[0, 1, 3, 4]], [0, 0, case.tank.length, case.water.depth])
    # probes: each case probe lies between its two wall faces, at the recorded weight
    for wp, p in zip(rc.probes, case.probes):
        pts = numbers(entry(d / "system/controlDict", f"functions/{wp.group}/probeLocations")).reshape(-1, 3)
        f0, f1 = pts[wp.columns[0], :2], pts[wp.columns[1], :2]
        assert np.allclose((1 - wp.weight) * f0 + wp.weight * f1, [p.x, p.y], atol=1e-12)
        assert entry(d / "system/controlDict", f"functions/{wp.group}/patch") == p.wall
        assert entry(d / "system/controlDict", f"functions/{wp.group}/type") == "patchProbes"
    # the pressure reference sits in a cell centre just under the roof
    ref = numbers(entry(d / "system/fvSolution", "PIMPLE/pRefPoint"))
    assert ref[1] == pytest.approx(case.tank.height - 0.01)
    # snapshot writes at the case's snapshot times
    snap = float(entry(d / "system/controlDict", "functions/snapshot0/writeInterval"))
    assert snap == case.run.snapshot_times[0]


def test_sway_dictionaries(tmp_path):
    case, rc = render(tmp_path, SWAY)
    check_common(case, rc, tmp_path)
    dm = tmp_path / "constant/dynamicMeshDict"
    assert entry(dm, "dynamicFvMesh") == "dynamicMotionSolverFvMesh"
    assert entry(dm, "motionSolver") == "solidBody"
    assert entry(dm, "solidBodyMotionFunction") == "oscillatingLinearMotion"
    assert np.allclose(numbers(entry(dm, "amplitude")), [SWAY["amplitude"], 0, 0], rtol=0, atol=0)
    assert float(entry(dm, "omega")) == pytest.approx(2 * math.pi / SWAY["period"], rel=5e-6)
    # fluid at rest relative to the tank: U(0) = (A omega, 0, 0)
    u = numbers(entry(tmp_path / "0/U", "internalField"))
    assert u == pytest.approx([SWAY["amplitude"] * 2 * math.pi / SWAY["period"], 0, 0], rel=5e-6)
    assert int(entry(tmp_path / "system/decomposeParDict", "numberOfSubdomains")) == 2
    # auto momentum convection: second order for a translating tank
    assert entry(tmp_path / "system/fvSchemes", "divSchemes/div(rhoPhi,U)") == "Gauss linearUpwind grad(U)"


def test_roll_dictionaries_and_table(tmp_path):
    case, rc = render(tmp_path, ROLL, frame="lab")
    check_common(case, rc, tmp_path)
    dm = tmp_path / "constant/dynamicMeshDict"
    assert entry(dm, "solidBodyMotionFunction") == "tabulated6DoFMotion"
    assert np.allclose(numbers(entry(dm, "CofG")), [*ROLL["pivot"], 0])
    assert TABLE_FILE in entry(dm, "timeDataFileName")
    # the table: (t ((x y z) (roll pitch yaw))) rows; yaw = the roll angle in degrees
    lines = [ln for ln in (tmp_path / "constant" / TABLE_FILE).read_text().splitlines()
             if ln.strip() and not ln.startswith("//")]
    rows = numbers("\n".join(lines[2:])).reshape(-1, 7)
    assert len(rows) == int(lines[0]) and lines[1] == "("
    tm = TankMotion.from_case(case)
    assert np.allclose(rows[:, 6], np.degrees(tm.angle(rows[:, 0])), rtol=0, atol=1e-12)
    assert np.all(rows[:, 1:6] == 0.0)
    assert rows[0, 0] < 0 and rows[-1, 0] > case.run.end_time
    peak = np.abs(rows[:, 6]).max()
    assert peak == pytest.approx(ROLL["amplitude"], rel=1e-4)
    # on a rotating mesh auto momentum convection is first-order upwind (docs/openfoam.md)
    assert entry(tmp_path / "system/fvSchemes", "divSchemes/div(rhoPhi,U)") == "Gauss upwind"


@pytest.mark.parametrize("motion", ["roll", "sway", "table"])
def test_tank_frame_body_force_is_motion_py_at_every_point(tmp_path, motion):
    """The tank frame (the default for a rotating tank, settable for any): a static mesh at the
    tank's coordinates, the fluid at rest in it, and a table whose body force, as OpenFOAM applies
    it, is motion.py's tank-frame body force everywhere in the tank to round-off (a roll, a sway
    forced into the tank frame, a table that translates and rotates from off rest)."""
    if motion == "table":
        case = table_case(tmp_path)
        settings = OpenFOAMSolver().resolve_settings(case, {"resolution": 0.02, "max_courant": 0.4})
        d = tmp_path / "case"
        rc = render_case(case, settings, d, processes=2)
    else:
        d = tmp_path
        case, rc = render(d, ROLL if motion == "roll" else SWAY, frame="auto" if motion == "roll" else "tank")
        check_common(case, rc, d)
    assert rc.frame == "tank" and rc.motion_kind == "static"
    assert entry(d / "constant/dynamicMeshDict", "dynamicFvMesh") == "staticFvMesh"
    assert np.allclose(numbers(entry(d / "0/U", "internalField")), 0.0, rtol=0, atol=0)
    fv = d / "constant/fvOptions"
    assert entry(fv, "tankMotion/type") == "tabulatedAccelerationSource"
    table = d / "constant" / entry(fv, "tankMotion/timeDataFileName").split("/")[-1].strip('"')
    rows = acceleration_rows(table)
    assert rows[0, 0] < 0 and rows[-1, 0] > case.run.end_time
    assert np.all(rows[:, [3, 4, 5, 7, 8]] == 0.0)  # in-plane acceleration, rotation about z
    tm = TankMotion.from_case(case)
    g = np.array([0.0, -case.gravity])
    L, H = case.tank.length, case.tank.height
    pts = np.array([[0, 0], [L, 0], [L, H], [0, H], [0.37 * L, 0.61 * H]])
    for row in rows[1::97]:
        expected = tm.body_force(pts, row[0])
        assert np.allclose(openfoam_body_force(row, pts, g), expected, rtol=0, atol=1e-12), row[0]
    # the second-order momentum scheme: no rotating mesh
    assert entry(d / "system/fvSchemes", "divSchemes/div(rhoPhi,U)") == "Gauss linearUpwind grad(U)"


def test_lab_frame_has_no_body_force_and_frame_is_checked(tmp_path):
    case, rc = render(tmp_path, SWAY)
    assert rc.frame == "lab" and rc.acceleration is None
    r = subprocess.run(["foamDictionary", str(tmp_path / "constant/fvOptions"), "-keywords"], env=openfoam_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.split() == ["FoamFile"]
    with pytest.raises(InputError, match="frame.*auto \\| lab \\| tank"):
        OpenFOAMSolver().resolve_settings(case, {"resolution": 0.02, "frame": "ship"})


def test_momentum_convection_setting_overrides_auto_and_rejects_unknown_schemes(tmp_path):
    case = make_case(ROLL)
    solver = OpenFOAMSolver()
    settings = solver.resolve_settings(case, {"resolution": 0.02, "momentum_convection": "linearUpwind",
                                              "frame": "lab"})
    render_case(case, settings, tmp_path, processes=1)
    assert entry(tmp_path / "system/fvSchemes", "divSchemes/div(rhoPhi,U)") == "Gauss linearUpwind grad(U)"
    with pytest.raises(InputError, match="momentum_convection.*linearUpwind \\| upwind \\| auto"):
        solver.resolve_settings(case, {"resolution": 0.02, "momentum_convection": "QUICK"})
