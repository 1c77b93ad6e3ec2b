"""End-to-end interFoam runs (short and coarse): physics of the probes, snapshots, logs, failures.

- Case 1 sway at 20 mm for 0.5 s, serial: P1 is hydrostatic rho g (h - y) before the first impact,
  and P1, P3 follow linear sloshing theory (the `linear` solver) while the motion is still small;
  the free surface is in the tank frame and holds the water's area; the mesh moved as motion.py says.
- A roll case in parallel (decomposePar, mpirun, reconstructPar) follows linear theory too, in the
  tank frame (the default for rotation) and on a rotating mesh.
- A water column (dam break) starts with its exact volume and keeps it.
- A broken template value fails the run with FOAM's message and keeps the logs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import pyvista as pv
from scipy.integrate import solve_ivp

from workbench.model.case import load_case
from workbench.errors import WorkbenchError
from workbench.solvers.linear.solver import LinearModel
from workbench.rundir.directory import load_run
from workbench.execution.runner import run_case
from workbench.rundir.snapshots import read_surface

from helpers import ROLL, make_case

pytestmark = pytest.mark.openfoam


def linear_pressure(case, t):
    """The linear modal solution at the case's probes (reference while the motion is small)."""
    model = LinearModel(case, 32)
    sol = solve_ivp(model.rhs, (0.0, float(t[-1])), np.zeros(2 * model.n), t_eval=t, method="DOP853",
                    rtol=1e-10, atol=1e-12)
    beta = sol.y[: model.n].T
    return {p.name: model.pressure(t, beta, p.x, p.y) for p in case.probes}


def dam_break_bottom_pressure(x, height, width, rho, g, n_terms=2000):
    """Bottom pressure of a water column (wall at x = 0) at the instant it is released.

    p solves Laplace's equation with p = 0 on the top and the free face x = width, dp/dn = rho g n_y
    on the walls: p = rho g (H - y) - (2 rho g / H) sum_n cosh(k_n x) cos(k_n y) / (k_n^2 cosh(k_n a)),
    k_n = (2n + 1) pi / (2H). At the bottom y = 0.
    """
    k = (2 * np.arange(n_terms) + 1) * np.pi / (2 * height)
    ratio = (np.exp(k * (x - width)) + np.exp(-k * (x + width))) / (1 + np.exp(-2 * k * width))
    return rho * g * height - (2 * rho * g / height) * np.sum(ratio / k**2)


@pytest.fixture(scope="module")
def sway_run(tmp_path_factory):
    case = load_case("case1")
    case = replace(case, run=replace(case.run, snapshot_times=(0.0, 0.25, 0.5))).with_end_time(0.5)
    root = tmp_path_factory.mktemp("runs")
    out = run_case(case, "openfoam", {"resolution": 0.02, "processes": 1}, runs_root=root, show_progress=False)
    return case, out.record


def test_sway_run_is_complete_with_meta(sway_run):
    case, rec = sway_run
    m = rec.meta
    assert rec.complete, m.get("error")
    assert m["counts"] == {"cells": 60 * 30}
    d = m["details"]
    assert d["processes"] == 1 and d["time_steps"] == m["steps"] >= 500  # maxDeltaT = 1 ms
    assert d["openfoam_version"] and d["motion_function"] == "oscillatingLinearMotion"
    assert d["mesh_motion_max_error_m"] < 1e-6
    assert d["ullage_max_alpha"] < 1e-3  # the pressure reference stayed in the air
    assert d["initial_water_area_m2"] == pytest.approx(case.water.area, rel=1e-12)
    for log in ("log.blockMesh", "log.setFields", "log.interFoam"):
        assert (rec.path / log).stat().st_size > 0
    assert (rec.path / "system" / "controlDict").is_file()


def test_sway_probes_hydrostatic_then_linear(sway_run):
    case, rec = sway_run
    df = rec.probes()
    t = df["t"].to_numpy()
    assert len(df) == 501 and np.allclose(np.diff(t), 1e-3)
    rho, g, h = case.fluid.density, case.gravity, case.water.depth
    p1 = case.probes[0]
    hydro = rho * g * (h - p1.y)
    early = t <= 0.1  # before the first impact (the first wave needs ~T/2 to cross the tank)
    assert np.all(np.abs(df["P1"][early] - hydro) < 0.05 * hydro)
    assert df["P1"].iloc[0] == pytest.approx(hydro, rel=2e-3)  # at rest: hydrostatic less the air's 0.1 %
    lin = linear_pressure(case, t)
    for name in ("P1", "P3"):
        err = np.abs(df[name].to_numpy() - lin[name]) / (rho * g * h)
        assert err.max() < 0.05, (name, err.max())
    # the sway pushes the water to one side: P1 and P3 depart from hydrostatic in opposite senses
    assert (df["P1"].iloc[-1] - hydro) * (df["P3"].iloc[-1] - hydro) < 0


def test_sway_snapshots_in_tank_frame(sway_run):
    case, rec = sway_run
    names = {f.name for f in rec.snapshot_files()}
    for t in ("0.0000", "0.2500", "0.5000"):
        assert {f"surface_t{t}.csv", f"surface_t{t}.vtu"} <= names
        # the field wherever interFoam has a pressure: not at t = 0 (0/ holds no p before the first step)
        assert (f"field_t{t}.vtu" in names) == (t != "0.0000")
    t0, (line0,) = read_surface(rec.path / "snapshots" / "surface_t0.0000.csv")
    assert np.allclose(line0[:, 1], case.water.depth, atol=1e-9)
    for t in ("0.2500", "0.5000"):
        tt, lines = read_surface(rec.path / "snapshots" / f"surface_t{t}.csv")
        assert len(lines) == 1
        x, y = lines[0][:, 0], lines[0][:, 1]
        # tank frame: spans the tank from wall to wall (the lab-frame tank has moved by A sin(omega t))
        assert x.min() == 0.0 and x.max() == case.tank.length
        order = np.argsort(x)
        area = np.trapezoid(y[order], x[order])
        assert area == pytest.approx(case.water.area, rel=0.02)
    grid = pv.read(rec.path / "snapshots" / "field_t0.5000.vtu")
    assert grid.n_cells == 1800 and {"pressure", "velocity", "water_fraction"} <= set(grid.cell_data)
    assert np.allclose(grid.bounds[:4], [0, case.tank.length, 0, case.tank.height], atol=1e-6)
    # gauge pressure: ~0 in the air, about hydrostatic at the bottom (the tank accelerates: 25 %)
    water = np.asarray(grid.cell_data["water_fraction"])
    p = np.asarray(grid.cell_data["pressure"])
    # the air's own column, rho_air g H ~ 6 Pa, is left in (the probes remove it): 2 % of the water's
    assert np.abs(p[water < 0.01]).max() < 0.02 * case.fluid.density * 9.81 * case.water.depth
    bottom = np.asarray(grid.cell_centers().points)[:, 1] < 0.02
    assert np.median(p[bottom & (water > 0.99)]) == pytest.approx(case.fluid.density * 9.81 * case.water.depth,
                                                                  rel=0.25)


@pytest.mark.parametrize("frame", ["tank", "lab"])
def test_roll_in_parallel_follows_linear_theory(tmp_path, frame):
    """Both frames: the tank frame (the default for a rotating tank: static mesh, the motion as
    body forces) and the lab frame (the mesh rotates with the tank)."""
    case = make_case(ROLL, probes=[{"name": "P1", "x": 0.0, "y": 0.05}, {"name": "P2", "x": 1.0, "y": 0.05}],
                     end_time=0.3, snapshots=(0.3,))
    rec = run_case(case, "openfoam", {"resolution": 0.025, "processes": 2, "frame": frame}, runs_root=tmp_path,
                   show_progress=False).record
    assert rec.complete, rec.meta.get("error")
    d = rec.meta["details"]
    assert d["processes"] == 2 and d["frame"] == frame
    if frame == "tank":
        assert d["motion_function"] == "staticFvMesh" and d["body_force"] == "tabulatedAccelerationSource"
    else:
        assert d["motion_function"] == "tabulated6DoFMotion"
        assert d["mesh_motion_max_error_m"] < 1e-6
    assert (rec.path / "log.decomposePar").is_file() and (rec.path / "log.reconstructPar").is_file()
    assert not list(rec.path.glob("processor*"))
    df = rec.probes()
    t = df["t"].to_numpy()
    lin = linear_pressure(case, t)
    scale = case.fluid.density * case.gravity * case.water.depth
    for name in ("P1", "P2"):
        assert np.max(np.abs(df[name].to_numpy() - lin[name])) < 0.05 * scale
    assert (rec.path / "snapshots" / "surface_t0.3000.csv").is_file()


def test_water_column_starts_exact_and_keeps_its_volume(tmp_path):
    # box edges off the 20 mm grid lines: the cut cells get their exact fractions
    case = make_case({"type": "none"}, water={"box": [{"x": [0.0, 0.33], "y": [0.0, 0.27]}]},
                     probes=[{"name": "B", "x": 0.11, "y": 0.0}, {"name": "R", "x": 1.0, "y": 0.01}],
                     end_time=0.2, snapshots=(0.2,))
    rec = run_case(case, "openfoam", {"resolution": 0.02, "processes": 1}, runs_root=tmp_path,
                   show_progress=False).record
    assert rec.complete, rec.meta.get("error")
    assert rec.meta["details"]["initial_water_area_m2"] == pytest.approx(0.33 * 0.27, rel=1e-12)
    assert rec.meta["details"]["motion_function"] == "staticFvMesh"
    df = rec.probes()
    # under the column at release: the impulsive pressure (72 % of hydrostatic at x = 0.11 m)
    assert df["B"].iloc[0] == pytest.approx(dam_break_bottom_pressure(0.11, 0.27, 0.33, 1000.0, 9.81), rel=0.03)
    assert abs(df["R"].iloc[0]) < 1.0  # the far wall is dry: gauge 0
    grid = pv.read(rec.path / "snapshots" / "field_t0.2000.vtu")
    alpha = grid.cell_data["water_fraction"]
    assert alpha.sum() * 0.02 * 0.02 == pytest.approx(0.33 * 0.27, rel=1e-3)


def test_broken_template_fails_with_message_and_logs(tmp_path):
    import shutil

    from workbench.solvers.foam.render import TEMPLATE_ROOT

    tpl = tmp_path / "tpl"
    shutil.copytree(TEMPLATE_ROOT / "sloshing2D", tpl)
    schemes = tpl / "system" / "fvSchemes"
    schemes.write_text(schemes.read_text().replace("div(phi,alpha)  Gauss vanLeer;", "div(phi,alpha)  Gauss vanLeeer;"))
    case = make_case(ROLL, end_time=0.05, snapshots=())
    with pytest.raises(WorkbenchError, match="Unknown discretisation type vanLeeer"):
        run_case(case, "openfoam", {"resolution": 0.05, "processes": 1, "template": str(tpl)},
                 runs_root=tmp_path / "runs", show_progress=False)
    (run,) = [p for p in (tmp_path / "runs" / "unit").iterdir() if p.name.startswith("openfoam-")]
    rec = load_run(run)
    assert rec.status == "failed"
    assert "interFoam failed" in rec.meta["error"] and "vanLeeer" in rec.meta["log_tail"]
    assert "fvSchemes" in rec.meta["error"]
    assert "vanLeeer" in (run / "log.interFoam").read_text()
    assert (run / "log.blockMesh").is_file() and (run / "log.setFields").is_file()
