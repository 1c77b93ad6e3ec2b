"""Unit tests of the OpenFOAM leg's pure-Python parts (no OpenFOAM needed).

Each numerical helper is checked against a known answer: exact number formatting, exact cell
area fractions, face bracketing, OpenFOAM's Catmull-Rom interpolation, the motion table's accuracy,
the gauge correction, the free-surface contour and the probe-file parser.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.model.case import case_from_dict, load_case
from workbench.errors import InputError
from workbench.solvers.foam import readback
from workbench.solvers.foam.foamfile import foam_number, foam_vector, read_foam_list
from workbench.solvers.foam.mesh import FoamMesh, wall_probes
from workbench.solvers.foam.motion_tables import TABLE_TOLERANCE, build_motion_table, catmull_rom
from workbench.solvers.foam.render import render_case
from workbench.solvers.foam.solver import OpenFOAMSolver
from workbench.model.motion import TankMotion


def make_case(motion: dict, water: dict | None = None, probes=None, tank=(1.0, 0.5), end_time=0.5,
              snapshots=(0.25,)):
    raw = {
        "name": "unit", "gravity": 9.81,
        "tank": {"length": tank[0], "height": tank[1]},
        "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "water": water or {"depth": 0.13},
        "motion": motion,
        "probes": probes or [{"name": "P1", "x": 0.0, "y": 0.05}, {"name": "P2", "x": tank[0], "y": 0.033},
                             {"name": "B", "x": 0.4, "y": 0.0}, {"name": "T", "x": 0.61, "y": tank[1]}],
        "run": {"end_time": end_time, "probe_interval": 0.001, "snapshot_times": list(snapshots)},
    }
    return case_from_dict(raw, None)


SWAY = {"type": "sway", "amplitude": 0.04, "period": 1.3}
ROLL = {"type": "roll", "amplitude": 6.0, "period": 1.6, "pivot": [0.5, 0.1]}


def test_foam_number_round_trips_exactly():
    for v in (0.1, 1 / 3, 2 * math.pi / 1.74, 1e-6, -0.0625, 998.2, 1e300):
        assert float(foam_number(v)) == v
    assert foam_number(3) == "3" and foam_number(2.0) == "2" and foam_number(0.0) == "0"
    assert foam_vector((0.5, 0.25)) == "(0.5 0.25 0)"
    with pytest.raises(ValueError):
        foam_number(float("nan"))


def test_box_fractions_are_exact_area_fractions():
    mesh = FoamMesh(1.0, 0.5, 10, 5)  # 0.1 m cells
    case = make_case(SWAY, water={"box": [{"x": [0.05, 0.32], "y": [0.0, 0.17]}, {"x": [0.6, 1.0], "y": [0.3, 0.41]}]})
    frac = mesh.box_fractions(case.water.boxes).reshape(mesh.ny, mesh.nx)
    assert frac.sum() * mesh.dx * mesh.dy == pytest.approx(case.water.area, rel=1e-12)
    assert frac[0, 0] == pytest.approx(0.5)  # x 0.05..0.1 of the first cell
    assert frac[1, 3] == pytest.approx(0.2 * 0.7)  # x 0.3..0.32, y 0.1..0.17
    assert frac[4, 9] == pytest.approx(0.11 / 0.1 - 1.0)  # y 0.4..0.41
    assert frac.max() <= 1.0 and frac.min() >= 0.0


def test_cell_centres_follow_blockmesh_numbering():
    mesh = FoamMesh(1.2, 0.6, 6, 3)
    c = mesh.cell_centres()
    assert np.allclose(c[1], [0.3, 0.1]) and np.allclose(c[6], [0.1, 0.3])  # x fastest, then y
    assert np.array_equal(mesh.cell_index(c), np.arange(mesh.n_cells))


def test_wall_probes_bracket_each_probe_and_interpolate_to_it():
    case = make_case(SWAY)
    mesh = FoamMesh.for_case(case, 0.02)
    for wp, p in zip(wall_probes(case, mesh), case.probes):
        f0, f1 = np.array(wp.faces)
        at = (1 - wp.weight) * f0 + wp.weight * f1
        assert np.allclose(at, [p.x, p.y], atol=1e-12), (p, wp)
        assert np.linalg.norm(f1 - f0) == pytest.approx(mesh.dy if p.wall in ("left", "right") else mesh.dx)
    # probe at a corner: clamped to the first two faces, weight 0 -> the corner face's value
    corner = make_case(SWAY, probes=[{"name": "C", "x": 0.0, "y": 0.0}])
    (wp,) = wall_probes(corner, FoamMesh.for_case(corner, 0.02))
    assert wp.faces[0] == (0.0, 0.01) and wp.weight == 0.0


def test_catmull_rom_is_openfoams_formula():
    xs = np.linspace(0.0, 1.0, 11)
    quad = lambda x: 3 * x**2 - 2 * x + 1
    x = np.array([0.15, 0.47, 0.93])
    ys = quad(xs)[:, None]
    # Catmull-Rom reproduces quadratics in interior intervals (central-difference tangents are exact)
    assert np.allclose(catmull_rom(x[:2], xs, ys)[:, 0], quad(x[:2]), atol=1e-14)
    # knots are interpolated, mid-interval value is (-y0 + 9 y1 + 9 y2 - y3) / 16
    y = np.sin(xs)[:, None]
    assert np.allclose(catmull_rom(xs[1:], xs, y)[:, 0], np.sin(xs[1:]), atol=1e-15)
    mid = catmull_rom(np.array([0.35]), xs, y)[0, 0]
    assert mid == pytest.approx((-y[2, 0] + 9 * y[3, 0] + 9 * y[4, 0] - y[5, 0]) / 16, abs=1e-15)
    # third-order convergence on a smooth function
    errs = []
    for n in (21, 41, 81):
        xs = np.linspace(0, 1, n)
        xq = np.linspace(0.1, 0.9, 333)
        errs.append(np.max(np.abs(catmull_rom(xq, xs, np.sin(3 * xs)[:, None])[:, 0] - np.sin(3 * xq))))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(order > 2.7), order


@pytest.mark.parametrize("motion", [ROLL, {"type": "roll", "amplitude": 20.0, "period": 0.8, "pivot": [0.0, 0.5]}])
def test_motion_table_reproduces_motion_module(motion):
    case = make_case(motion, end_time=2.0)
    tm = TankMotion.from_case(case)
    table = build_motion_table(tm, case, 2.0)
    assert table.max_error <= TABLE_TOLERANCE
    assert table.times[0] < 0.0 and table.times[-1] > 2.0
    # independent check on random times and tank points, with OpenFOAM's interpolation of the table
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 2.0, 200))
    pts = rng.uniform([0, 0], [1.0, 0.5], (20, 2))
    vals = np.column_stack([table.translation, np.radians(table.yaw_deg)])
    it = catmull_rom(t, table.times, vals)
    c, s = np.cos(it[:, 2])[:, None], np.sin(it[:, 2])[:, None]
    rel = pts[None] - table.cofg
    moved = table.cofg + it[:, None, :2] + np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], -1)
    assert np.max(np.abs(moved - tm.tank_to_lab(pts, t))) < 1e-6


def test_gauge_pressure_removes_the_air_column():
    case = make_case(SWAY)
    tm = TankMotion.from_case(case)
    t = np.array([0.0, 0.3])
    air_xy = np.array([[0.5, 0.49], [0.75, 0.49]])  # the reference cell may change between steps
    probes = np.array([[0.0, 0.05], [0.5, 0.2]])
    # air at rest in the tank, pinned to 7 Pa at (0.5, 0.49): p = 7 + rho_air f . (r - r0) -> gauge 0
    f = tm.uniform_body_force(t)
    p_at = lambda r: 7.0 + 1.0 * np.einsum("tk,tpk->tp", f, np.asarray(r)[None] - np.array([0.5, 0.49]))
    p_air = np.array([p_at([air_xy[k]])[k, 0] for k in range(2)])  # the chosen cell's pressure
    assert np.allclose(readback.gauge_pressure(p_at(probes), t, probes, p_air, air_xy, tm), 0.0, atol=1e-12)
    # a static water column of depth d under still air: gauge = (rho_w - rho_air) g d
    still = TankMotion.from_case(make_case({"type": "none"}))
    g, h, rho = 9.81, 0.13, 1000.0
    y = np.array([[0.0, 0.05]])
    p = np.array([[rho * g * (h - 0.05) + 1.0 * g * (0.49 - h)]])
    gauge = readback.gauge_pressure(p, np.array([0.0]), y, np.array([0.0]), np.array([[0.5, 0.49]]), still)
    assert gauge[0, 0] == pytest.approx((rho - 1) * g * (h - 0.05))


def test_air_reference_moves_to_a_dry_cell(tmp_path):
    d = tmp_path / "postProcessing" / "ullage" / "0"
    d.mkdir(parents=True)
    head = "# Probe 0 (0.5 0.49 0)\n# Probe 1 (0.25 0.49 0)\n# Probe 2 (0.75 0.49 0)\n#  Time\n"
    (d / "alpha.water").write_text(head + "0.1 0 0 0\n0.2 0.6 0 0\n0.3 1 0.2 1e-5\n0.4 1 1 0.9\n")
    (d / "p").write_text(head + "0.1 0 1 2\n0.2 0 1 2\n0.3 0 1 2\n0.4 0 1 2\n")

    class RC:
        path = tmp_path
        ullage = np.array([[0.5, 0.49], [0.25, 0.49], [0.75, 0.49]])

    air = readback.air_reference(RC)
    assert list(air.p) == [0, 1, 2, 2]  # pRef cell while dry, then the next dry one, then the driest
    assert np.allclose(air.xy[1], [0.25, 0.49]) and air.moved == 3 and air.wet_steps == 1


def test_surface_contour_of_a_layer_is_the_still_level():
    mesh = FoamMesh(1.0, 0.5, 50, 25)
    case = make_case(SWAY, water={"depth": 0.123})
    alpha = mesh.box_fractions(case.water.boxes).reshape(mesh.ny, mesh.nx)
    lines = readback.surface_polylines(alpha, mesh)
    assert len(lines) == 1
    line = lines[0]
    # alpha = 1 at the centre y = 0.11, alpha = f = 0.15 at y = 0.13: linear crossing of 0.5
    f = (0.123 - 0.12) / 0.02
    assert np.allclose(line[:, 1], 0.11 + 0.02 * 0.5 / (1 - f), atol=1e-12)
    assert np.all(np.abs(line[:, 1] - 0.123) <= 0.5 * mesh.dy)  # VOF contour: within half a cell
    assert line[:, 0].min() == 0.0 and line[:, 0].max() == 1.0
    assert np.all(np.diff(np.sort(line[:, 0])) > 0)


def test_surface_contour_of_a_box_is_closed_around_it():
    mesh = FoamMesh(1.0, 0.5, 50, 25)
    case = make_case({"type": "none"}, water={"box": [{"x": [0.2, 0.4], "y": [0.1, 0.3]}]})
    alpha = mesh.box_fractions(case.water.boxes).reshape(mesh.ny, mesh.nx)
    (line,) = readback.surface_polylines(alpha, mesh)
    assert np.allclose(line[0], line[-1])  # closed
    assert line[:, 0].min() == pytest.approx(0.2, abs=0.5 * mesh.dx)
    assert line[:, 1].max() == pytest.approx(0.3, abs=0.5 * mesh.dy)


def test_probe_file_parser(tmp_path):
    d = tmp_path / "wallPressure_left" / "0"
    d.mkdir(parents=True)
    (d / "p").write_text("# Probe 0 (0 0.01 0)\n# Probe 1 (0 0.03 0)\n#  Probe 0 1\n#  Time\n"
                         "  0.00012  1081.7  885.9\n  0.00026  1081.6  885.8\n")
    t, v = readback.read_probe_file(tmp_path / "wallPressure_left", "p")
    assert np.allclose(t, [0.00012, 0.00026]) and v.shape == (2, 2) and v[1, 1] == 885.8


def test_read_foam_list_reads_internal_field_and_points(tmp_path):
    f = tmp_path / "alpha.water"
    f.write_text("FoamFile\n{\n    class volScalarField;\n}\ndimensions [0 0 0 0 0 0 0];\n"
                 "internalField   nonuniform List<scalar>\n3\n(\n0\n0.5\n1\n)\n;\nboundaryField\n{\n}\n")
    assert np.allclose(read_foam_list(f), [0, 0.5, 1])
    pts = tmp_path / "points"
    pts.write_text("FoamFile\n{\n    class vectorField;\n}\n\n2\n(\n(0 0 -0.01)\n(1.5 0.25 0.01)\n)\n")
    assert np.allclose(read_foam_list(pts, "vector"), [[0, 0, -0.01], [1.5, 0.25, 0.01]])


def test_render_sway_case_carries_the_case_values(tmp_path):
    case = make_case(SWAY)
    solver = OpenFOAMSolver()
    settings = solver.resolve_settings(case, {"resolution": 0.02})
    rc = render_case(case, settings, tmp_path, processes=2)
    dm = (tmp_path / "constant" / "dynamicMeshDict").read_text()
    assert "oscillatingLinearMotion" in dm and "amplitude       (0.04 0 0);" in dm
    assert f"omega           {foam_number(2 * math.pi / 1.3)};" in dm
    u = (tmp_path / "0" / "U").read_text()
    line = next(ln for ln in u.splitlines() if ln.startswith("internalField"))
    ux = float(line.split("(")[1].split()[0])
    assert ux == pytest.approx(0.04 * 2 * math.pi / 1.3, rel=1e-15) and line.endswith(" 0 0);")
    assert "numberOfSubdomains 2;" in (tmp_path / "system" / "decomposeParDict").read_text()
    assert "{{" not in dm and "{%" not in (tmp_path / "system" / "controlDict").read_text()
    assert rc.mesh.nx == 50 and rc.mesh.ny == 25 and rc.table is None


def test_render_roll_case_writes_rigid_rotation_and_table(tmp_path):
    """On the rotating mesh (frame = lab; the default for a roll is the tank frame)."""
    case = make_case(ROLL)
    settings = OpenFOAMSolver().resolve_settings(case, {"resolution": 0.05, "frame": "lab"})
    rc = render_case(case, settings, tmp_path)
    assert "tabulated6DoFMotion" in (tmp_path / "constant" / "dynamicMeshDict").read_text()
    assert (tmp_path / "constant" / "tankMotion.dat").is_file()
    u = read_foam_list(tmp_path / "0" / "U", "vector")
    tm = TankMotion.from_case(case)
    assert np.allclose(u[:, :2], tm.tank_point_velocity(rc.mesh.cell_centres(), 0.0), rtol=0, atol=1e-15)
    assert np.abs(u[:, :2]).max() > 0.01  # the tank turns at t = 0


def test_settings_are_checked():
    case = load_case("case1")
    solver = OpenFOAMSolver()
    for key, value in (("max_courant", 0.0), ("processes", -1), ("n_correctors", 0), ("resolution", -0.01),
                       ("template", "no-such-template"), ("frame", "ship")):
        with pytest.raises(InputError, match=key if key != "template" else "template"):
            solver.resolve_settings(case, {key: value})
    with pytest.raises(InputError, match="resolution"):
        FoamMesh.for_case(case, 0.5)  # fewer than 4 cells across
    s = solver.resolve_settings(case, {})
    assert set(solver.settings_help) == set(solver.default_settings(case))
    assert s["resolution"] == 0.005 and solver.resolve_settings(case, {}, "quick")["resolution"] == 0.01
    assert len(s["template_sha256"]) == 64
    assert [label for label, _ in solver.bench_settings(case)] == ["serial", "parallel"]


def test_interfoam_log_detects_a_collapsed_time_step():
    """A time step that keeps shrinking against a fixed Courant number (seen on spheric10 at 10 mm,
    t = 2.29 s: dt 1e-5 -> 1e-50 s at Co = 0.51) ends the run instead of hanging it; ordinary small
    steps, or a dip that recovers, do not."""
    from workbench.solvers.foam.execute import InterFoamLog

    def feed(log, dts):
        log("Starting time loop")
        t = 0.0
        for dt in dts:
            log("Courant Number mean: 0.004 max: 0.51")
            log(f"deltaT = {dt!r}")
            t += dt
            log(f"Time = {t!r}")

    healthy = InterFoamLog(max_delta_t=1e-3)
    feed(healthy, [1e-4] * 100 + [1e-10] * 20 + [1e-4] * 100)
    assert healthy.stalled() is None and healthy.steps == 220
    collapsed = InterFoamLog(max_delta_t=1e-3)
    feed(collapsed, [1e-4 * 0.5 ** k for k in range(200)])
    why = collapsed.stalled()
    assert why is not None and "collapsed" in why and "max_courant" in why
