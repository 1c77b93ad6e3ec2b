"""Verification: every solver of the plan on small cases with a known answer (:mod:`.checks`).

:func:`verification_tasks` gives the runs (check x solver) for a plan; :func:`verification_rows`
measures each run and returns the rows of the report's verification table and of
``reports/latest/verification.json``: {solver, check, value, unit, bound, passed, verdict, reason, ...}.
A run that failed, or a solver that cannot run a check's case, is a row too (not passed, or not
applicable), so the table is always complete.

**A check one run cannot decide.** The particle schemes are chaotic: their initial lattice rearranges
within the first tenth of a second, and a difference in the last bit (another machine, another
numba) gives another arrangement and another value. Measured in this project: the free-sloshing
period of ``mps-enhanced`` at 10 mm 2.3-4.2 % over four ensemble members (bound 3 %), 1.9 % and 4.2 %
from the same code on two machines; the dam break of ``mps-traditional`` 7.4 and 15.5 % in two runs.
So where a solver is ``chaotic`` (``Solver.chaotic``: the MPS schemes; the level set's and interFoam's
values agreed to every digit on both machines) and its run's value lies within a factor
:data:`UNDECIDED_FACTOR` of the bound, the check is *undecided by one run*:
:func:`undecided_member_tasks` gives members 1..:data:`VERIFICATION_MEMBERS` - 1 of it (the
ensemble's negligible perturbations, :mod:`workbench.solvers.perturbation`), and the row becomes the
members' verdict (:func:`ensemble_verdict`): ``pass`` when every member is inside the bound,
``fail`` when none is, ``scatter`` when the bound lies inside the members' range, with the median as
the row's value and every member's value beside it. A solver that is not chaotic and a clear-cut value
keep the one run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from workbench.execution.plan import RunTask, TaskResult
from workbench.rundir.directory import RunRecord

from .checks import CHECKS, Check, Measurement

__all__ = ["CHECKS", "Check", "Measurement", "verification_tasks", "verification_rows", "rows_from_runs",
           "undecided_member_tasks", "ensemble_verdict", "row_verdict", "UNDECIDED_FACTOR", "VERIFICATION_MEMBERS"]

#: a value within this factor of the bound (bound / f .. bound * f) is undecided by one run of a chaotic
#: solver: about the members' spread measured here (free sloshing of mps-enhanced 2.3-4.2 %, a factor
#: 1.8; the dam break of mps-traditional 7.4-15.5 %, a factor 2.1)
UNDECIDED_FACTOR = 2.0
#: members of an undecided check, the plan's run included (three more runs of a check case: 5-90 s
#: in the quick plan)
VERIFICATION_MEMBERS = 4
#: purpose of a member 1.. run of a verification check
MEMBER_PURPOSE = "verification-member:"


def _overrides(check: Check, solver_name: str, case) -> dict[str, Any]:
    from workbench.solvers.registry import get_solver

    return {"resolution": check.spacing} if "resolution" in get_solver(solver_name).settings else {}


def verification_tasks(solvers: list[str], profile: str) -> list[RunTask]:
    tasks = []
    for check in CHECKS.values():
        case = check.case()
        for solver in solvers:
            tasks.append(RunTask(case, solver, _overrides(check, solver, case), profile, f"verification:{check.name}"))
    return tasks


def _row(check: Check, solver: str, status: str, record: RunRecord | None, reason: str = "") -> dict[str, Any]:
    row: dict[str, Any] = {"solver": solver, "check": check.name, "title": check.title, "quantity": check.quantity,
                           "unit": check.unit, "bound": check.bound, "bound_text": check.bound_text,
                           "reason": check.reason, "spacing_m": check.spacing, "value": None, "passed": False,
                           "status": status, "note": reason, "details": {}}
    if record is not None:
        row["run_dir"] = str(record.path)
        row["resolution"] = record.resolution
    if status == "skipped":
        row.update(passed=None, note=reason or "the solver cannot run this case")
        return row
    if record is None or not record.complete:
        row["note"] = reason or "the run did not complete"
        return row
    try:
        m = check.measure(check.case(), record)
    except Exception as err:  # a broken record is a failed check, not a crash of the report
        row["note"] = f"could not be measured: {type(err).__name__}: {err}"
        return row
    row["details"] = m.details
    row["value"] = None if m.value is None else round(float(m.value), 4)
    row["passed"] = m.value is not None and m.value <= check.bound
    if m.note:
        row["note"] = m.note
    return row


def _result_row(check: Check, r: TaskResult) -> dict[str, Any]:
    status = "complete" if r.status in ("complete", "reused") else r.status
    record = RunRecord(r.run_dir) if r.run_dir is not None and (Path(r.run_dir) / "meta.json").is_file() else None
    return _row(check, r.task.solver, status, record, r.reason)


def verification_rows(results: list[TaskResult]) -> list[dict[str, Any]]:
    """The table's rows from the verification tasks a plan executed (members 1.. of an undecided check,
    purpose ``verification-member:<check>``, folded into their check's row)."""
    from workbench.solvers.base import MEMBER

    members: dict[tuple[str, str], list[tuple[int, dict[str, Any]]]] = {}
    for r in results:
        if r.task.purpose.startswith(MEMBER_PURPOSE):
            check = CHECKS[r.task.purpose[len(MEMBER_PURPOSE):]]
            members.setdefault((check.name, r.task.solver), []).append(
                (int(r.task.overrides.get(MEMBER, 0)), _result_row(check, r)))
    rows = []
    for r in results:
        if not r.task.purpose.startswith("verification:"):
            continue
        check = CHECKS[r.task.purpose.split(":", 1)[1]]
        row = _result_row(check, r)
        more = sorted(members.get((check.name, r.task.solver), []), key=lambda item: item[0])
        rows.append(ensemble_verdict(check, row, [(0, row)] + more) if more else _single_verdict(row))
    return rows


def _single_verdict(row: dict[str, Any]) -> dict[str, Any]:
    row["verdict"] = row_verdict(row)
    return row


def row_verdict(row: dict[str, Any]) -> str:
    """``pass``, ``fail``, ``scatter`` (members on both sides of the bound) or ``n/a``; a row of an older
    record without a verdict takes it from ``passed``."""
    if row.get("verdict") in ("pass", "fail", "scatter", "n/a"):
        return row["verdict"]
    return "n/a" if row.get("passed") is None else "pass" if row["passed"] else "fail"


def _median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def ensemble_verdict(check: Check, first: dict[str, Any], members: list[tuple[int, dict[str, Any]]]) -> dict[str, Any]:
    """The row of a check measured on several ensemble members (``members``: (index, single-run row),
    member 0 the plan's run): the median value, every member's value, and the verdict of all of them. A
    member that did not run or could not be measured counts as outside the bound."""
    row = dict(first)
    values = [m["value"] for _, m in members if m["value"] is not None]
    inside = sum(1 for _, m in members if m["passed"])
    n = len(members)
    row["members"] = [{"member": k, "value": m["value"], "passed": bool(m["passed"]),
                       **({"run_dir": m["run_dir"]} if "run_dir" in m else {}), **({"note": m["note"]} if m["note"] else {})}
                      for k, m in members]
    row["n_members"] = n
    row["n_inside"] = inside
    row["value_range"] = [min(values), max(values)] if values else None
    row["value"] = round(_median(values), 4) if values else None
    row["verdict"] = "pass" if inside == n else "fail" if inside == 0 else "scatter"
    row["passed"] = inside == n
    spread = (f"{min(values):.3g}-{max(values):.3g} {check.unit}".rstrip() if values else "no value")
    row["note"] = (f"{n} ensemble members ({spread}, median {row['value']:.3g}): {inside} of {n} inside the bound"
                   if values else f"{n} ensemble members, none measured") + (
        "; the bound lies inside the solver's own scatter" if row["verdict"] == "scatter" else "")
    return row


def undecided(row: dict[str, Any]) -> bool:
    """Whether one run's value lies within :data:`UNDECIDED_FACTOR` of the check's bound."""
    value, bound = row.get("value"), row.get("bound")
    return (value is not None and bound is not None and row.get("passed") is not None and "members" not in row
            and bound / UNDECIDED_FACTOR <= value <= bound * UNDECIDED_FACTOR)


def undecided_member_tasks(results: list[TaskResult], rows: list[dict[str, Any]] | None = None,
                           members: int = VERIFICATION_MEMBERS) -> list[RunTask]:
    """Members 1..members-1 of every verification run a chaotic solver left undecided (see the module's
    docstring): ordinary runs of their own key, reused when they exist."""
    from workbench.solvers.base import MEMBER
    from workbench.solvers.registry import get_solver

    rows = verification_rows(results) if rows is None else rows
    open_ = {(r["check"], r["solver"]) for r in rows if undecided(r)}
    tasks = []
    for r in results:
        if not r.task.purpose.startswith("verification:"):
            continue
        name = r.task.purpose.split(":", 1)[1]
        solver = get_solver(r.task.solver)
        if (name, r.task.solver) not in open_ or not solver.chaotic or solver.ensemble_perturbation is None:
            continue
        tasks += [RunTask(r.task.case, r.task.solver, {**r.task.overrides, MEMBER: k}, r.task.profile,
                          MEMBER_PURPOSE + name) for k in range(1, members)]
    return tasks


def rows_from_runs(runs_root: Path | None, profile: str, solvers: list[str] | None = None) -> list[dict[str, Any]]:
    """The table's rows from the newest matching runs in a run root (``workbench report``)."""
    from workbench.compare.case_compare import latest_runs

    rows = []
    for check in CHECKS.values():
        runs = latest_runs(check.case(), runs_root, profile=profile)
        for solver, record in runs.items():
            if solvers is not None and solver not in solvers:
                continue
            asked = record.requested_resolution
            if asked is not None and not math.isclose(asked, check.spacing, rel_tol=1e-9):
                continue  # a run at another spacing is not this check
            row = _row(check, solver, "complete" if record.complete else "failed", record,
                       "" if record.complete else str(record.meta.get("error") or ""))
            rows.append(_with_recorded_members(check, row, record, runs_root))
    return rows


def _with_recorded_members(check: Check, row: dict[str, Any], record: RunRecord, runs_root: Path | None):
    """A check's row with the members of its run found in the run root (``workbench report``): the same
    verdict the plan gave, when the plan ran members of it."""
    from workbench.compare.ensembles import find_members, member_index

    if not record.complete:
        return _single_verdict(row)
    found = [m for m in find_members(record, runs_root) if m.path != record.path]
    if not found:
        return _single_verdict(row)
    members = [(member_index(record), row)] + [(member_index(m), _row(check, row["solver"], "complete", m))
                                               for m in found]
    return ensemble_verdict(check, row, sorted(members, key=lambda item: item[0]))
