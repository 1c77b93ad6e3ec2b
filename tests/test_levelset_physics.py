"""Physics tests of the level-set solver: hydrostatics, the linear sloshing period, a long Case 1 run.

Every run goes through the runner, so the run directory (probes.csv, area.csv, meta.json,
snapshots) is what a user gets.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import curve_fit

from workbench.model.case import case_from_dict, load_case
from workbench.model.theory import natural_periods
from workbench.execution.runner import run_case

TANK = {"length": 1.2, "height": 0.6}
FLUID = {"density": 998.2, "kinematic_viscosity": 1.0e-6}
DEPTH = 0.12


def _case(tmp_path, name, motion, end_time, probes, water=None, snapshot_times=(), probe_interval=0.01):
    raw = {
        "name": name,
        "gravity": 9.81,
        "tank": dict(TANK),
        "fluid": dict(FLUID),
        "water": water or {"depth": DEPTH},
        "motion": motion,
        "probes": [{"name": n, "x": x, "y": y} for n, x, y in probes],
        "run": {"end_time": end_time, "probe_interval": probe_interval, "snapshot_times": list(snapshot_times)},
    }
    return case_from_dict(raw, tmp_path / f"{name}.toml")


def test_hydrostatic_tank_at_rest(tmp_path):
    """1 s at rest, 5 mm cells: P1 within 1 % of rho g (h - y) at every sample, speeds below 1e-3 m/s."""
    case = _case(tmp_path, "rest", {"type": "none"}, 1.0,
                 [("P1", 0.0, 0.02), ("P3", 1.2, 0.02), ("B", 0.6, 0.0), ("dry", 0.0, 0.3)], snapshot_times=[1.0])
    out = run_case(case, "levelset", {"resolution": 0.005}, runs_root=tmp_path / "runs", show_progress=False)
    probes = out.record.probes()
    rho_g = case.fluid.density * case.gravity
    assert len(probes) == 101
    np.testing.assert_allclose(probes["P1"], rho_g * (DEPTH - 0.02), rtol=0.01)
    np.testing.assert_allclose(probes["P3"], rho_g * (DEPTH - 0.02), rtol=0.01)
    np.testing.assert_allclose(probes["B"], rho_g * DEPTH, rtol=0.01)
    assert np.all(probes["dry"] == 0.0)  # a probe in air reads zero
    details = out.record.meta["details"]
    assert details["max_speed_m_s"] < 1e-3
    area = out.record.table("area.csv")
    assert np.abs(area["relative_change"]).max() < 1e-4
    assert (out.path / "snapshots" / "field_t1.0000.vtu").is_file()
    assert (out.path / "snapshots" / "surface_t1.0000.csv").is_file()


def _fit_period(t, signal, guess):
    def model(t, a, b, c, omega, decay):
        return np.exp(-decay * (t - t[0])) * (a * np.cos(omega * t) + b * np.sin(omega * t)) + c

    p0 = [np.std(signal), 0.0, float(np.mean(signal)), 2 * np.pi / guess, 0.0]
    popt, _ = curve_fit(model, t, signal, p0=p0, maxfev=20000)
    return 2 * np.pi / abs(popt[3]), popt


def test_small_amplitude_sloshing_first_mode_period(tmp_path):
    """Case 1's tank nudged by a smooth 5 mm displacement over 2 s, then free: the first-mode period
    from P1 - P3 (the antisymmetric wall pressure) within 2 % of linear theory (2.248 s), 10 mm cells."""
    t_pulse, amplitude = 2.0, 0.005
    t = np.linspace(0.0, 10.0, 1001)
    x = np.where(t < t_pulse, amplitude * (t / t_pulse - np.sin(2 * np.pi * t / t_pulse) / (2 * np.pi)), amplitude)
    table = pd.DataFrame({"t_s": t, "x_m": x, "y_m": 0.0, "theta_deg": 0.0})
    table.to_csv(tmp_path / "nudge.csv", index=False)
    case = _case(tmp_path, "nudge", {"type": "table", "table": "nudge.csv"}, 9.5,
                 [("P1", 0.0, 0.02), ("P3", 1.2, 0.02)])
    out = run_case(case, "levelset", {"resolution": 0.01}, runs_root=tmp_path / "runs", show_progress=False)
    probes = out.record.probes()
    free = probes[probes["t"] >= t_pulse + 0.5]
    signal = (free["P1"] - free["P3"]).to_numpy()
    expected = natural_periods(TANK["length"], DEPTH, 9.81, 1)[0]
    assert expected == pytest.approx(2.248, abs=1e-3)
    period, popt = _fit_period(free["t"].to_numpy(), signal, expected)
    # a linear, clearly resolved wave: wall elevation amplitude a few mm (pressure / rho g)
    elevation = math.hypot(popt[0], popt[1]) / 2 / (FLUID["density"] * 9.81)
    assert 5e-4 < elevation < 0.01
    assert abs(period / expected - 1.0) < 0.02, (period, expected)
    assert out.record.meta["details"]["area_max_abs_relative_change"] < 2e-3


@pytest.mark.validate
def test_case1_ten_seconds_keeps_its_water(tmp_path):
    """Case 1 at the default 5 mm for its full 10 s: completes, area within 1 %, sensible pressures."""
    case = load_case("case1")
    out = run_case(case, "levelset", runs_root=tmp_path / "runs", show_progress=False)
    meta = out.record.meta
    assert meta["status"] == "complete"
    area = out.record.table("area.csv")
    assert area["t"].iloc[-1] == pytest.approx(10.0)
    assert np.abs(area["relative_change"]).max() < 0.01
    probes = out.record.probes()
    assert len(probes) == 10001 and np.all(np.isfinite(probes[["P1", "P2", "P3", "P4"]].to_numpy()))
    # P1 sits 2 cm above the bottom: its median is near the still-water hydrostatic value
    rho_g = case.fluid.density * case.gravity
    assert 0.3 * rho_g * 0.10 < probes["P1"].median() < 3.0 * rho_g * 0.10
    json.dumps(meta["details"])  # the details are plain JSON


def test_small_enclosed_air_pockets_are_filled_and_the_ullage_is_not(tmp_path):
    """A trapped 1-cell bubble is filled (its area on record); a 5x5 pocket and the ullage stay air."""
    from workbench.solvers.levelset.solver import LevelSetRun, LevelSetSolver
    from workbench.rundir.directory import RunDirectory

    class Quiet:
        def message(self, m):
            pass

        def update(self, t, m):
            pass

    case = load_case("case1")
    solver = LevelSetSolver()
    settings = solver.resolve_settings(case, {}, profile="quick")
    run = LevelSetRun(case, settings, RunDirectory(tmp_path, case), Quiet())
    phi = run.state.phi
    h = run.h
    water = phi > 0
    phi[5, 2] = -0.3 * h  # a one-cell bubble in the water layer (rows 0..5 are water at 20 mm cells)
    phi[20:25, 0:5] = -0.5 * h  # a 25-cell pocket against the bottom: bigger than the limit
    assert settings["air_pocket_fill_cells"] == 4
    run.fill_air_pockets(settings["air_pocket_fill_cells"])
    assert phi[5, 2] == pytest.approx(0.5 * h)
    assert (phi[20:25, 0:5] < 0).all()
    assert ((phi > 0) == (water & ~_box(phi.shape, 20, 25, 0, 5))).all()
    assert run.pockets_filled == 1
    assert run.pocket_area_filled > 0


def _box(shape, i0, i1, j0, j1):
    out = np.zeros(shape, dtype=bool)
    out[i0:i1, j0:j1] = True
    return out
