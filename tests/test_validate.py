"""`workbench validate`: the verification table, the plan, costs, exit status, profile-keyed baselines."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import workbench.execution.runner as runner
from workbench.commands import validate as validate_mod
from workbench.errors import SolverFailure
from workbench.execution.costs import expected_wall_time, load_costs, record_costs
from workbench.execution.plan import RunTask, run_task
from workbench.model.case import load_case
from workbench.model.theory import natural_periods
from workbench.report.history import (check_verification_baseline, compare_with_baseline, write_baseline,
                                      write_verification_baseline)
from workbench.rundir.directory import RunRecord
from workbench.solvers.registry import get_solver
from workbench.verification import CHECKS, verification_rows, verification_tasks
from workbench.verification.published import martin_moyce_times

from helpers import SeriesSolver

ROOT = Path(__file__).parents[1]


def test_dam_break_case_snapshots_are_the_measured_instants_less_the_release_delay():
    case = CHECKS["dam_break"].case()
    width = case.water.boxes[0].x[1]
    assert list(case.run.snapshot_times) == martin_moyce_times(case.gravity, width)
    assert case.run.end_time > case.run.snapshot_times[-1]


def test_free_sloshing_case_is_linear_theory_s_case():
    """The check's own case: a full-width layer whose mode-1 period linear theory gives (2.052 s)."""
    case = CHECKS["free_sloshing"].case()
    T1 = natural_periods(case.tank.length, case.water.depth, case.gravity, 1)[0]
    assert T1 == pytest.approx(2.052, abs=1e-3)
    assert case.run.end_time >= 3 * T1  # three free periods after the step


def test_linear_solver_passes_the_checks_it_can_run(tmp_path):
    """The linear modal solution is exact for the tank at rest and for small free sloshing: the
    hydrostatic error is ~0 and the period error below 0.5 %; the dam break (a water column) is n/a."""
    results = [run_task(t, tmp_path / "runs", show_progress=False) for t in verification_tasks(["linear"], "quick")]
    rows = {r["check"]: r for r in verification_rows(results)}
    assert set(rows) == set(CHECKS)
    assert rows["hydrostatic"]["passed"] and rows["hydrostatic"]["value"] < 0.01
    assert rows["free_sloshing"]["passed"] and rows["free_sloshing"]["value"] < 0.5
    assert rows["free_sloshing"]["details"]["record"].startswith("wall pressure")
    assert rows["dam_break"]["passed"] is None and "full-width layer" in rows["dam_break"]["note"]


def test_a_wrong_answer_is_a_red_row(tmp_path):
    """A run whose wall pressure is 10 % too high fails the hydrostatic check with value 10 %."""
    task = verification_tasks(["linear"], "quick")[0]
    assert task.purpose == "verification:hydrostatic"
    good = run_task(task, tmp_path / "runs", show_progress=False)
    bad_dir = good.run_dir.parent / "linear-wrong"
    shutil.copytree(good.run_dir, bad_dir)
    probes = pd.read_csv(bad_dir / "probes.csv")
    cols = [c for c in probes.columns if c != "t"]
    probes[cols] *= 1.10
    probes.to_csv(bad_dir / "probes.csv", index=False)
    good.run_dir = bad_dir
    row = verification_rows([good])[0]
    assert row["passed"] is False and row["value"] == pytest.approx(10.0, rel=1e-3)


class FailingSolver(SeriesSolver):
    name = "failing"
    spacing = 0.05

    def run(self, case, settings, run_dir, progress):
        run_dir.sampler.push(0.0, [0.0] * len(case.probes))
        raise SolverFailure("pressure equation diverged", time=0.0, step=1)


def test_a_failed_run_is_a_row_and_the_plan_goes_on(tmp_path, monkeypatch, short_case):
    def solver_for(name):
        return FailingSolver() if name == "failing" else get_solver(name)

    monkeypatch.setattr(runner, "get_solver", solver_for)
    case = load_case(short_case(tmp_path, "short", 0.1))
    results = [run_task(RunTask(case, s, {}, "quick"), tmp_path / "runs", show_progress=False)
               for s in ("failing", "linear")]
    assert [r.status for r in results] == ["failed", "complete"]
    assert "pressure equation diverged" in results[0].reason and results[0].run_dir.is_dir()


def test_costs_are_recorded_and_give_the_expected_wall_time(tmp_path, short_case):
    case = load_case(short_case(tmp_path, "short", 0.2))
    rec = runner.run_case(case, "linear", runs_root=tmp_path / "runs", show_progress=False).record
    costs_file = tmp_path / "costs.csv"
    record_costs([rec], costs_file)
    costs = load_costs(costs_file)
    sec, source = expected_wall_time(costs, case.name, case.content_hash(), "linear", "default", None)
    assert sec == pytest.approx(rec.meta["wall_time_s"]) and "recorded" in source
    assert expected_wall_time(costs, case.name, case.content_hash(), "levelset", "default", 0.01)[0] is None
    assert rec.meta["elements"] == 32  # the linear solver counts its modes


def test_a_run_never_recorded_is_estimated_from_the_nearest_record_of_its_solver():
    """cost ~ N^1.5 T from the record nearest in element count, and said to be an estimate."""
    costs = pd.DataFrame([
        {"recorded": "2026-12-18", "case": "a", "case_hash": "x", "solver": "levelset", "profile": "quick",
         "resolution": "0.01", "elements": 1000, "end_time": 1.0, "wall_time_s": 10.0},
        {"recorded": "2026-12-18", "case": "b", "case_hash": "y", "solver": "levelset", "profile": "default",
         "resolution": "0.001", "elements": 10 ** 6, "end_time": 1.0, "wall_time_s": 9999.0}])
    costs = costs.astype({"resolution": str})
    sec, source = expected_wall_time(costs, "c", "z", "levelset", "default", 0.005, elements=4000, end_time=2.0)
    assert sec == pytest.approx(10.0 * 4 ** 1.5 * 2.0) and source.startswith("estimated from a")
    assert expected_wall_time(costs, "c", "z", "mps", "default", 0.005, elements=4000, end_time=2.0)[0] is None
    # a solver never run is estimated from a sibling of its package, and says whose record it is
    sec, source = expected_wall_time(costs, "c", "z", "levelset-new", "default", 0.005, elements=4000, end_time=2.0,
                                     kin=("levelset", "levelset-new"))
    assert sec == pytest.approx(10.0 * 4 ** 1.5 * 2.0) and source.startswith("estimated from levelset on a")


def test_the_mps_schemes_are_kin_for_the_cost_estimate():
    from workbench.commands.validate import _kin

    assert set(_kin("mps-enhanced")) == {"mps", "mps-traditional", "mps-enhanced"}
    assert _kin("levelset") == ("levelset",)


def test_quick_figures_are_not_compared_with_another_resolution_or_reference(tmp_path):
    metrics = {"case": "c", "content_hash": "h", "profile": "quick",
               "runs": {"mps": {"status": "complete", "resolution": 0.012}},
               "probes": {"P1": {"reference": "solver:openfoam", "reference_identity": "openfoam@0.01",
                                 "solvers": {"mps": {"summary": {"mean_abs_peak_error_pct": 40.0}}}}}}
    write_baseline(metrics, tmp_path)
    assert (tmp_path / "quick" / "c.json").is_file()
    worse = json.loads(json.dumps(metrics))
    worse["probes"]["P1"]["solvers"]["mps"]["summary"]["mean_abs_peak_error_pct"] = 60.0
    assert compare_with_baseline(worse, tmp_path).regressions  # same keys: a regression
    other_ref = json.loads(json.dumps(worse))
    other_ref["probes"]["P1"]["reference_identity"] = "openfoam@0.005"
    cmp = compare_with_baseline(other_ref, tmp_path)
    assert not cmp.regressions and any("reference" in n for n in cmp.not_compared)
    other_profile = json.loads(json.dumps(worse))
    other_profile["profile"] = "default"
    assert compare_with_baseline(other_profile, tmp_path).baseline is None  # no default baseline: none


def test_a_check_that_passed_at_the_baseline_and_fails_now_is_a_regression(tmp_path):
    rows = [{"solver": "mps", "check": "hydrostatic", "value": 1.0, "bound": 2.0, "passed": True},
            {"solver": "mps", "check": "free_sloshing", "value": 21.0, "bound": 3.0, "passed": False}]
    write_verification_baseline(rows, "quick", tmp_path)
    assert check_verification_baseline(rows, "quick", tmp_path) == []
    now = [dict(rows[0], value=2.5, passed=False), rows[1]]
    found = check_verification_baseline(now, "quick", tmp_path)
    assert len(found) == 1 and "hydrostatic" in found[0]
    assert check_verification_baseline(now, "default", tmp_path) == []


def test_a_failing_check_that_gets_worse_beyond_its_tolerance_is_a_regression(tmp_path):
    """The committed quick baseline holds mps hydrostatic at 17.4 % on a 2 % bound: 40 % must not pass unseen."""
    base = [{"solver": "mps", "check": "hydrostatic", "value": 17.4, "bound": 2.0, "passed": False},
            {"solver": "levelset", "check": "hydrostatic", "value": 0.1, "bound": 2.0, "passed": True}]
    write_verification_baseline(base, "quick", tmp_path)
    within = [dict(base[0], value=34.0), base[1]]  # < 17.4 + max(2, 17.4): the scatter of a chaotic scheme
    assert check_verification_baseline(within, "quick", tmp_path) == []
    worse = [dict(base[0], value=40.0), base[1]]
    found = check_verification_baseline(worse, "quick", tmp_path)
    assert len(found) == 1 and "hydrostatic / mps" in found[0] and "tolerance (17.4" in found[0]
    assert check_verification_baseline([dict(base[0], value=10.0), base[1]], "quick", tmp_path) == []  # better
    from workbench.report.history import verification_drift

    drifted = [base[0], dict(base[1], value=1.5)]  # passing, but most of the way to its bound
    assert len(verification_drift(drifted, "quick", tmp_path)) == 1
    assert verification_drift(base, "quick", tmp_path) == []


def test_validate_exits_one_when_a_failing_check_worsened_beyond_its_tolerance(tmp_path, monkeypatch, short_case):
    import workbench.verification as verification

    case = short_case(tmp_path, "short", 0.1)
    rows = [{"solver": "linear", "check": "hydrostatic", "value": 40.0, "bound": 2.0, "passed": False, "unit": "%",
             "title": "hydrostatic", "quantity": "q", "bound_text": "2 %", "reason": "r", "note": "",
             "spacing_m": 0.01, "run_dir": None}]
    monkeypatch.setattr(verification, "verification_rows", lambda results: rows)
    write_verification_baseline([dict(rows[0], value=17.4)], "default", tmp_path / "baselines")
    code = validate_mod.validate(cases=[str(case)], solvers=["linear"], runs_root=tmp_path / "runs",
                                 report_dir=tmp_path / "rep", verification=False, history_dir=tmp_path / "hist",
                                 baseline_dir=tmp_path / "baselines")
    assert code == 1
    html = (tmp_path / "rep" / "index.html").read_text()
    assert "worse now (40) by more than its tolerance" in html
    assert (tmp_path / "hist" / "verification.csv").is_file()


def _wb(*args, cwd):
    return subprocess.run([sys.executable, "-m", "workbench", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def test_validate_prints_its_plan_and_ends_with_a_report(tmp_path, short_case):
    case = short_case(tmp_path, "short", 0.5)
    r = _wb("validate", "--cases", case, "--solvers", "linear", "--runs", tmp_path / "runs", "--report",
            tmp_path / "rep", "--dry-run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"plan for profile 'default': {len(CHECKS) + 1} runs ({len(CHECKS)} verification, 1 validation)" in r.stderr
    assert "no recorded cost" in r.stderr and not (tmp_path / "rep").exists()
    assert "more ensemble members" not in r.stderr  # the linear solver is not chaotic: one run decides
    r = _wb("validate", "--cases", case, "--solvers", "linear", "--runs", tmp_path / "runs", "--report",
            tmp_path / "rep", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    n_runs = len(CHECKS) + 1
    assert f"[{n_runs}/{n_runs}]" in r.stderr and "ETA" in r.stderr
    ver = json.loads((tmp_path / "rep" / "verification.json").read_text())
    # the linear solver passes every check but the dam break, which it cannot run (a water column)
    applicable = [name for name in CHECKS if name != "dam_break"]
    assert {row["check"]: row["passed"] for row in ver["rows"]} == {**{name: True for name in applicable},
                                                                   "dam_break": None}
    html = (tmp_path / "rep" / "index.html").read_text()
    assert "Verification: known answers" in html
    assert f"{len(applicable)} of {len(applicable)} applicable checks pass" in html
    # the costs were recorded: a second plan knows them (and reuses the complete runs)
    costs = load_costs(tmp_path / "reports" / "history" / "run_costs.csv")
    assert set(costs["case"]) == {"short"} | {CHECKS[name].case().name for name in applicable}
    r = _wb("validate", "--cases", case, "--solvers", "linear", "--runs", tmp_path / "runs", "--report",
            tmp_path / "rep", "--dry-run", cwd=tmp_path)
    assert "complete run exists: reused" in r.stderr


def test_validate_exits_one_on_a_failed_run_and_still_writes_the_report(tmp_path, monkeypatch, short_case):
    def solver_for(name):
        return FailingSolver() if name == "linear" else get_solver(name)

    monkeypatch.setattr(runner, "get_solver", solver_for)
    monkeypatch.chdir(tmp_path)
    case = short_case(tmp_path, "short", 0.1)
    code = validate_mod.validate(cases=[str(case)], solvers=["linear"], runs_root=tmp_path / "runs",
                                 report_dir=tmp_path / "rep", verification=False)
    assert code == 1
    runs = json.loads((tmp_path / "rep" / "validation_runs.json").read_text())["runs"]
    assert [r["status"] for r in runs] == ["failed"]
    html = (tmp_path / "rep" / "index.html").read_text()
    assert "1 run(s) failed" in html and "pressure equation diverged" in html
    assert (tmp_path / "rep" / "report.pdf").stat().st_size > 1000


def test_bad_inputs_stop_validate_before_anything_runs(tmp_path):
    for args, text in ((["--solvers", "sph"], "not in the validation plan"),
                       (["--cases", tmp_path / "missing.toml"], "case file not found")):
        r = _wb("validate", *args, "--runs", tmp_path / "runs", "--report", tmp_path / "rep", cwd=tmp_path)
        assert r.returncode == 2 and text in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not (tmp_path / "runs").exists() and not (tmp_path / "rep").exists()


def test_oscillation_period_of_the_verification_uses_the_cleanest_record(tmp_path):
    """A run with a centre-of-mass table is measured from it (a clean sinusoid here) even when its
    wall pressures are noise."""
    from workbench.verification.checks import free_sloshing_period

    case = CHECKS["free_sloshing"].case()
    period = natural_periods(case.tank.length, case.water.depth, case.gravity, 1)[0] * 1.04
    t = np.arange(0.0, case.run.end_time, 0.002)
    rng = np.random.default_rng(0)
    run = tmp_path / "run"
    run.mkdir()
    (run / "meta.json").write_text(json.dumps({"status": "complete", "case": {"name": case.name}}))
    pd.DataFrame({"t": t, **{p.name: rng.normal(0, 100, len(t)) for p in case.probes}}).to_csv(run / "probes.csv",
                                                                                                  index=False)
    pd.DataFrame({"t": t, "x_m": 0.5 + 1e-3 * np.exp(-0.1 * t) * np.sin(2 * np.pi * t / period),
                  "y_m": 0.05}).to_csv(run / "centre_of_mass.csv", index=False)
    m = free_sloshing_period(case, RunRecord(run))
    assert m.details["record"] == "centre of mass x"
    assert m.value == pytest.approx(4.0, abs=0.05)


def test_convergence_adds_two_coarser_grids_of_the_plan_s_level_set_run():
    """--convergence: the plan's own level-set grid is the study's fine grid (its run is reused), two
    coarser ones (ratio 1.5 >= 1.3) join the plan, only for cases with an experiment."""
    tasks = validate_mod.build_tasks(["spheric10", "case1"], ["levelset"], "quick", verification=False,
                                     convergence=True)
    study = [t for t in tasks if t.purpose == "convergence"]
    assert [t.case.name for t in study] == ["spheric10", "spheric10"]
    fine = get_solver("levelset").default_settings(load_case("spheric10"), "quick")["resolution"]
    assert [t.overrides["resolution"] for t in study] == pytest.approx([2.25 * fine, 1.5 * fine])
    assert validate_mod.convergence_grids(load_case("spheric10"), "quick", "levelset")[-1] == fine


def test_a_refusal_in_the_plan_is_one_readable_line():
    from workbench.commands.validate import _shortened

    reason = "/x/dam.toml: water: the linear solver needs a full-width layer (allowed: water.depth (not [[water.box]]))"
    assert _shortened(reason, "/x/dam.toml") == reason[len("/x/dam.toml: "):]
    long = _shortened("word " * 60, "")
    assert long.endswith(" ...") and len(long) <= 114 and "wor ..." not in long
