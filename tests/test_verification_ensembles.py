"""Verification checks that one run of a chaotic solver cannot decide: members, their verdict, the
baseline gate and the report's cell (workbench/verification/__init__.py)."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from workbench.commands import validate as validate_mod
from workbench.execution.plan import RunTask, TaskResult, run_task
from workbench.report.history import check_verification_baseline, verification_drift, write_verification_baseline
from workbench.solvers.base import MEMBER
from workbench.solvers.registry import get_solver
from workbench.verification import (CHECKS, UNDECIDED_FACTOR, VERIFICATION_MEMBERS, ensemble_verdict, row_verdict,
                                    undecided_member_tasks, verification_rows, verification_tasks)


def test_the_particle_schemes_are_chaotic_and_the_grid_solvers_are_not():
    assert all(get_solver(s).chaotic for s in ("mps", "mps-traditional", "mps-enhanced"))
    assert not any(get_solver(s).chaotic for s in ("levelset", "linear"))


def _result(check: str, solver: str, value: float, bound: float = 3.0) -> tuple[TaskResult, dict]:
    case = CHECKS[check].case()
    task = RunTask(case, solver, {"resolution": CHECKS[check].spacing}, "quick", f"verification:{check}")
    row = {"check": check, "solver": solver, "value": value, "bound": bound, "passed": value <= bound}
    return TaskResult(task, "complete"), row


@pytest.mark.parametrize("value, solver, expected", [
    (3.0 * 1.4, "mps-enhanced", True),             # 4.2 % on a 3 % bound: inside the factor
    (3.0 / UNDECIDED_FACTOR * 1.01, "mps", True),  # just inside bound / factor
    (3.0 / UNDECIDED_FACTOR * 0.9, "mps", False),  # clearly inside the bound: one run decides
    (3.0 * UNDECIDED_FACTOR * 1.1, "mps", False),  # clearly outside
    (3.0 * 1.4, "levelset", False),                # not chaotic: its one run stands
])
def test_members_are_asked_only_where_one_chaotic_run_cannot_decide(value, solver, expected):
    result, row = _result("free_sloshing", solver, value)
    tasks = undecided_member_tasks([result], [row])
    if not expected:
        assert tasks == []
        return
    assert [t.overrides[MEMBER] for t in tasks] == list(range(1, VERIFICATION_MEMBERS))
    assert all(t.purpose == "verification-member:free_sloshing" and t.overrides["resolution"] == 0.01
               and t.solver == solver and t.profile == "quick" for t in tasks)


def test_the_members_verdict_is_pass_fail_or_scatter_with_the_median():
    check = CHECKS["free_sloshing"]

    def members(*values):
        return [(k, {"value": v, "passed": v is not None and v <= check.bound, "note": ""}) for k, v in enumerate(values)]

    split = ensemble_verdict(check, {"value": 4.18, "passed": False, "note": ""}, members(4.18, 3.61, 2.34, 3.91))
    assert split["verdict"] == "scatter" and split["passed"] is False
    assert split["value"] == pytest.approx((3.61 + 3.91) / 2) and split["value_range"] == [2.34, 4.18]
    assert split["n_inside"] == 1 and split["n_members"] == 4 and "inside the solver's own scatter" in split["note"]
    assert [m["value"] for m in split["members"]] == [4.18, 3.61, 2.34, 3.91]
    good = ensemble_verdict(check, {"value": 1.0, "passed": True, "note": ""}, members(1.0, 2.0, 2.9))
    assert good["verdict"] == "pass" and good["passed"] is True and good["value"] == 2.0
    # a member that could not be measured counts as outside the bound
    broken = ensemble_verdict(check, {"value": 1.0, "passed": True, "note": ""}, members(1.0, None, 2.0))
    assert broken["verdict"] == "scatter" and broken["value_range"] == [1.0, 2.0]
    assert ensemble_verdict(check, {"value": 9.0, "passed": False, "note": ""}, members(9.0, 4.0))["verdict"] == "fail"
    assert row_verdict({"passed": None}) == "n/a" and row_verdict({"passed": True}) == "pass"


def test_members_runs_fold_into_their_check_s_row(tmp_path):
    """Member runs (here copies of a real run with their wall pressure raised by 0, 1 and 3 %) are
    measured by the check's own function and become one row: median 0.5 %, range 0-3 %, scatter."""
    task = verification_tasks(["linear"], "quick")[0]
    assert task.purpose == "verification:hydrostatic"
    first = run_task(task, tmp_path / "runs", show_progress=False)
    results = [first]
    for k, factor in ((1, 1.01), (2, 1.03)):
        copy = first.run_dir.parent / f"linear-member{k}"
        shutil.copytree(first.run_dir, copy)
        probes = pd.read_csv(copy / "probes.csv")
        cols = [c for c in probes.columns if c != "t"]
        probes[cols] *= factor
        probes.to_csv(copy / "probes.csv", index=False)
        member = RunTask(task.case, "linear", {**task.overrides, MEMBER: k}, "quick", "verification-member:hydrostatic")
        results.append(TaskResult(member, "complete", copy))
    rows = verification_rows(results)
    assert len(rows) == 1
    row = rows[0]
    assert row["n_members"] == 3 and row["verdict"] == "scatter" and row["n_inside"] == 2
    assert row["value_range"][0] == pytest.approx(0.0, abs=1e-3) and row["value_range"][1] == pytest.approx(3.0, rel=1e-3)
    assert row["value"] == pytest.approx(1.0, rel=1e-3)
    assert [m["member"] for m in row["members"]] == [0, 1, 2]


def test_the_gate_reads_the_verdict_scatter_is_drift_and_all_members_out_is_a_regression(tmp_path):
    base = [{"solver": "mps-enhanced", "check": "free_sloshing", "value": 1.9, "bound": 3.0, "passed": True},
            {"solver": "mps", "check": "free_sloshing", "value": 25.0, "bound": 3.0, "passed": False}]
    write_verification_baseline(base, "quick", tmp_path)
    scatter = dict(base[0], value=3.76, passed=False, verdict="scatter", value_range=[2.34, 4.18], n_members=4,
                   n_inside=1)
    assert check_verification_baseline([scatter, base[1]], "quick", tmp_path) == []
    drift = verification_drift([scatter, base[1]], "quick", tmp_path)
    assert len(drift) == 1 and "1 of 4 ensemble members inside" in drift[0]
    out = dict(scatter, value=4.5, verdict="fail", value_range=[3.2, 5.0], n_inside=0)
    found = check_verification_baseline([out, base[1]], "quick", tmp_path)
    assert len(found) == 1 and "0 of 4 members inside" in found[0]
    # the baseline keeps the verdict and the range, and a failing ensemble is held to the tolerance rule
    write_verification_baseline([scatter], "default", tmp_path)
    saved = json.loads((tmp_path / "default" / "verification.json").read_text())["rows"][0]
    assert saved["verdict"] == "scatter" and saved["value_range"] == [2.34, 4.18] and saved["n_members"] == 4
    assert check_verification_baseline([dict(out, value=7.0)], "default", tmp_path) == []  # <= 3.76 + 3.76
    assert len(check_verification_baseline([dict(out, value=7.6)], "default", tmp_path)) == 1
    # an ensemble baseline whose members spread wider than the tolerance: a median inside that spread is
    # not a regression, one above every member and the tolerance is
    wide = dict(scatter, check="dam_break", value=4.39, value_range=[0.07, 15.05])
    write_verification_baseline([wide], "wide", tmp_path)
    assert check_verification_baseline([dict(wide, value=12.0)], "wide", tmp_path) == []
    found = check_verification_baseline([dict(wide, value=16.0, verdict="fail")], "wide", tmp_path)
    assert len(found) == 1 and "above every member of the baseline's ensemble, up to 15.05" in found[0]


def test_the_report_cell_of_an_ensemble_gives_median_range_and_count():
    from workbench.report.build import _verification_context

    row = {"check": "free_sloshing", "solver": "mps-enhanced", "title": "t", "quantity": "q", "bound_text": "<= 3 %",
           "reason": "r", "spacing_m": 0.01, "unit": "%", "value": 3.76, "passed": False, "verdict": "scatter",
           "value_range": [2.34, 4.18], "n_members": 4, "n_inside": 1, "note": "4 ensemble members"}
    ctx = _verification_context([row, dict(row, solver="mps", value=25.0, verdict="fail", value_range=[24.0, 26.0],
                                           n_inside=0)])
    cells = {s: c for s, c in zip(ctx["solvers"], ctx["rows"][0]["cells"])}
    assert cells["mps-enhanced"]["cls"] == "warn" and cells["mps-enhanced"]["text"] == "3.76 % (2.34-4.18, 1/4)"
    assert cells["mps"]["cls"] == "fail"
    assert ctx["scatter"] == 1 and ctx["members"] == VERIFICATION_MEMBERS and ctx["undecided_factor"] == UNDECIDED_FACTOR


def test_validate_runs_the_members_of_an_undecided_check_and_reports_them(tmp_path, monkeypatch, short_case, capsys):
    """The level set's dam break (7.8 % on a 10 % bound at a/30) is undecided by the factor-2 rule; made
    chaotic for this test, the plan runs its members 1..3 after the first pass and the row is theirs."""
    from workbench.solvers.levelset.solver import LevelSetSolver

    monkeypatch.setattr(LevelSetSolver, "chaotic", True)
    case = short_case(tmp_path, "short", 0.1)
    code = validate_mod.validate(cases=[str(case)], solvers=["levelset"], profile="quick", runs_root=tmp_path / "runs",
                                 report_dir=tmp_path / "rep", history_dir=tmp_path / "hist",
                                 baseline_dir=tmp_path / "baselines")
    assert code == 0
    err = capsys.readouterr().err
    assert "undecided by one run" in err and "dam_break / levelset" in err
    assert "gets 3 more ensemble members after the plan" in err  # the plan says so before it runs
    rows = {r["check"]: r for r in json.loads((tmp_path / "rep" / "verification.json").read_text())["rows"]}
    dam = rows["dam_break"]
    assert dam["n_members"] == VERIFICATION_MEMBERS and [m["member"] for m in dam["members"]] == [0, 1, 2, 3]
    assert dam["verdict"] in ("pass", "scatter", "fail") and dam["value_range"][0] <= dam["value"] <= dam["value_range"][1]
    assert "n_members" not in rows["hydrostatic"]  # decided by its one run (0 %)
    # the members are ordinary runs: `workbench report` finds them and gives the same row
    from workbench.verification import rows_from_runs

    again = {r["check"]: r for r in rows_from_runs(tmp_path / "runs", "quick", ["levelset"])}
    assert again["dam_break"]["n_members"] == VERIFICATION_MEMBERS
    assert again["dam_break"]["value"] == dam["value"] and again["dam_break"]["verdict"] == dam["verdict"]
