"""Verification: every solver of the plan on small cases with a known answer (:mod:`.checks`).

:func:`verification_tasks` gives the runs (check x solver) for a plan; :func:`verification_rows`
measures each run and returns the rows of the report's verification table and of
``reports/latest/verification.json``: {solver, check, value, unit, bound, passed, reason, ...}.
A run that failed, or a solver that cannot run a check's case, is a row too (not passed, or not
applicable), so the table is always complete.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from workbench.execution.plan import RunTask, TaskResult
from workbench.rundir.directory import RunRecord

from .checks import CHECKS, Check, Measurement

__all__ = ["CHECKS", "Check", "Measurement", "verification_tasks", "verification_rows", "rows_from_runs"]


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


def verification_rows(results: list[TaskResult]) -> list[dict[str, Any]]:
    """The table's rows from the verification tasks a plan executed."""
    rows = []
    for r in results:
        if not r.task.purpose.startswith("verification:"):
            continue
        check = CHECKS[r.task.purpose.split(":", 1)[1]]
        status = "complete" if r.status in ("complete", "reused") else r.status
        record = RunRecord(r.run_dir) if r.run_dir is not None and (Path(r.run_dir) / "meta.json").is_file() else None
        rows.append(_row(check, r.task.solver, status, record, r.reason))
    return rows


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
            rows.append(_row(check, solver, "complete" if record.complete else "failed", record,
                             "" if record.complete else str(record.meta.get("error") or "")))
    return rows
