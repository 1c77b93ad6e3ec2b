"""Simulation ensembles: members that really differ, are stated, keyed and reused; the settings that
make them; the plan's ensemble tasks; the records found from any working directory."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from workbench.errors import InputError
from workbench.model.case import load_case
from workbench.solvers.base import MEMBER, SEED
from workbench.solvers.perturbation import POSITION_FRACTION, displaced_positions, surface_displacement
from workbench.solvers.registry import get_solver

SMALL_CASE = '''
name = "small_sway"
description = "a small swayed tank for ensemble tests"
gravity = 9.81
[tank]
length = 0.4
height = 0.2
[fluid]
density = 1000.0
kinematic_viscosity = 1.0e-6
[water]
depth = 0.06
[motion]
type = "sway"
amplitude = 0.02
period = 0.9
[[probes]]
name = "P1"
x = 0.0
y = 0.03
[run]
end_time = 0.6
probe_interval = 0.002
'''


@pytest.fixture
def small_case(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL_CASE)
    return load_case(path)


def test_perturbations_are_bounded_seeded_and_smooth():
    pos = np.zeros((500, 2))
    moved = displaced_positions(pos, 0.01, seed=3)
    assert 0 < np.abs(moved).max() <= POSITION_FRACTION * 0.01
    np.testing.assert_array_equal(moved, displaced_positions(pos, 0.01, seed=3))
    assert not np.array_equal(moved, displaced_positions(pos, 0.01, seed=4))
    x = np.linspace(0.0, 1.2, 2401)
    d = surface_displacement(x, 1.2, 1e-4, seed=5)
    assert np.abs(d).max() == pytest.approx(1e-4, rel=1e-9)
    assert np.abs(np.diff(d)).max() < 0.02 * 1e-4 * 2401 / 100  # no cell-to-cell wiggle: smooth in x


def test_interfoam_member_water_is_the_displaced_surface_in_exact_cell_fractions(small_case):
    from workbench.solvers.foam.mesh import FoamMesh

    mesh = FoamMesh.for_case(small_case, 0.01)
    plain = mesh.box_fractions(small_case.water.boxes).reshape(mesh.ny, mesh.nx)
    x = (np.arange(mesh.nx) + 0.5) * mesh.dx
    shift = surface_displacement(x, small_case.tank.length, 3e-5, seed=1)
    member = mesh.box_fractions(small_case.water.boxes, shift).reshape(mesh.ny, mesh.nx)
    # each column gains exactly its displacement of water, all of it in the cell holding the surface
    np.testing.assert_allclose((member - plain).sum(axis=0) * mesh.dy, shift, atol=1e-15)
    changed = np.flatnonzero(np.abs(member - plain).max(axis=1) > 0)
    face = round(small_case.water.depth / mesh.dy)  # the surface lies on this cell face: a raise fills the
    assert set(changed) == {face - 1, face}  # cell above it, a fall empties the cell below


def test_member_settings_key_each_member_and_leave_the_ordinary_run_alone(small_case):
    solver = get_solver("levelset")
    ordinary = solver.resolve_settings(small_case, {}, "quick")
    assert MEMBER not in ordinary and solver.resolve_settings(small_case, {MEMBER: 0}, "quick") == ordinary
    one = solver.resolve_settings(small_case, {MEMBER: 1}, "quick")
    assert one[MEMBER] == 1 and one[SEED] == 1
    assert solver.resolve_settings(small_case, {MEMBER: 2, SEED: 99}, "quick")[SEED] == 99


@pytest.mark.parametrize("solver, overrides, words", [
    ("linear", {MEMBER: 1}, "defines no ensemble perturbation"),
    ("levelset", {MEMBER: -1}, "--set ensemble_member"),
    ("levelset", {MEMBER: "2"}, "must be an integer"),
    ("levelset", {SEED: 4}, "member 0 is the unperturbed run"),
    ("mps", {MEMBER: True}, "must be an integer"),
])
def test_bad_member_settings_are_one_line(small_case, solver, overrides, words):
    with pytest.raises(InputError) as err:
        get_solver(solver).resolve_settings(small_case, overrides, "quick")
    assert words in str(err.value) and "\n" not in str(err.value)


def test_an_mps_member_starts_from_a_displaced_lattice(small_case):
    from workbench.solvers.mps.simulation import Simulation

    solver = get_solver("mps-enhanced")
    settings = solver.resolve_settings(small_case, {}, "quick")
    plain = Simulation(small_case, settings, solver.scheme_for(settings))
    member = Simulation(small_case, solver.resolve_settings(small_case, {MEMBER: 2}, "quick"),
                        solver.scheme_for(settings))
    shift = member.pos - plain.pos
    n = plain.n_fluid
    assert 0 < np.abs(shift[:n]).max() <= POSITION_FRACTION * settings["resolution"] + 1e-15
    assert np.abs(shift[n:]).max() == 0.0  # walls and dummies stay


def test_ensemble_members_differ_are_stated_and_are_reused(small_case, tmp_path, capsys):
    from workbench.commands.ensemble import ensemble

    runs = tmp_path / "runs"
    assert ensemble(str(small_case.path), "levelset", 3, profile="quick", runs_root=runs) == 0
    dirs = sorted(p for p in (runs / "small_sway").iterdir() if not p.name.startswith("."))
    assert len(dirs) == 3  # three keys
    metas = {json.loads((d / "meta.json").read_text())["ensemble"]["member"]: d for d in dirs}
    assert sorted(metas) == [0, 1, 2]
    stated = json.loads((metas[1] / "meta.json").read_text())["ensemble"]
    assert stated["seed"] == 1 and "at most" in stated["perturbation"] and "mm" in stated["perturbation"]
    p0, p1 = (pd.read_csv(metas[k] / "probes.csv")["P1"].to_numpy() for k in (0, 1))
    assert not np.array_equal(p0, p1)  # they really differ ...
    assert np.abs(p1 - p0).max() < 0.2 * np.abs(p0).max()  # ... by a small amount at this mild sway
    out = capsys.readouterr()
    assert "3 member(s) of levelset" in out.out or "no impacts to summarise" in out.out
    # asked again: every member is reused, nothing runs
    stamps = {d: (d / "meta.json").stat().st_mtime_ns for d in dirs}
    assert ensemble(str(small_case.path), "levelset", 3, profile="quick", runs_root=runs) == 0
    assert {d: (d / "meta.json").stat().st_mtime_ns for d in dirs} == stamps
    # the solver's run in a comparison is member 0, even when its settings are no longer the
    # defaults (a later version added a setting) and a perturbed member is newer
    from workbench.compare.case_compare import latest_runs

    meta0 = json.loads((metas[0] / "meta.json").read_text())
    meta0["settings"]["cfl"] = 0.123
    meta0["finished"] = "2000-01-01T00:00:00+00:00"
    (metas[0] / "meta.json").write_text(json.dumps(meta0))
    assert latest_runs(small_case, runs, profile="quick")["levelset"].path == metas[0]


def test_ensemble_on_a_local_dask_cluster_names_itself_in_every_line(small_case, tmp_path, capsys):
    """`workbench ensemble --jobs 2`: the cluster's lines (where it runs, the expected wall time,
    each member's start and end) begin with the calling command's name, not validate's. One member
    of the linear solver: the lines, not the physics (a levelset member compiles in each worker)."""
    from workbench.commands.ensemble import ensemble

    assert ensemble(str(small_case.path), "linear", 1, profile="quick", runs_root=tmp_path / "runs", jobs=2) == 0
    err = capsys.readouterr().err
    assert "ensemble: on a local Dask cluster of 2 worker process(es)" in err
    assert "ensemble: expected wall time on 2 worker(s)" in err
    assert "ensemble: started small_sway/linear" in err and "ensemble: [1/1] small_sway/linear" in err
    assert "validate" not in err, err


def test_validate_plans_members_for_cases_with_an_experiment_and_perturbable_solvers():
    from workbench.commands import validate as validate_mod

    tasks = validate_mod.build_tasks(["spheric10", "case1"], ["linear", "levelset", "mps-enhanced"], "quick",
                                     verification=False, ensemble=3)
    members = [t for t in tasks if t.purpose == "ensemble"]
    assert [(t.case.name, t.solver, t.overrides[MEMBER]) for t in members] == [
        ("spheric10", "levelset", 1), ("spheric10", "levelset", 2),
        ("spheric10", "mps-enhanced", 1), ("spheric10", "mps-enhanced", 2)]
    assert len([t for t in tasks if t.purpose == "validation"]) == 6
    with pytest.raises(InputError, match="--ensemble"):
        validate_mod.validate(cases=["spheric10"], ensemble=0, dry_run=True)


def test_the_recorded_costs_are_found_from_any_working_directory(tmp_path, monkeypatch):
    from workbench.execution import costs

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("WORKBENCH_RECORDS", raising=False)
    from workbench.files import records_dir

    assert records_dir().is_absolute() and (records_dir() / "history" / "run_costs.csv").is_file()
    assert costs.COSTS_FILE.is_absolute()
    monkeypatch.setenv("WORKBENCH_RECORDS", str(tmp_path / "elsewhere"))
    assert records_dir() == tmp_path / "elsewhere"


def test_a_figure_with_nothing_to_show_is_a_one_line_note(tmp_path):
    from matplotlib.backends.backend_pdf import PdfPages

    from workbench.report.build import _FigureSink
    from workbench.report import figures

    notes = []
    with PdfPages(tmp_path / "x.pdf") as pdf:
        sink = _FigureSink(tmp_path, pdf)

        def empty():
            raise figures.NothingToShow("no impacts were detected in the reference")

        assert sink.guarded(empty, "case_P1_impacts", "caption", notes) is None
    assert notes == ["case_P1_impacts: no impacts were detected in the reference"]
    assert not (tmp_path / "figures" / "case_P1_impacts.png").exists()
