"""A plan of runs: independent (case, solver, settings) tasks, executed one after another.

``workbench validate`` builds its plan as a list of :class:`RunTask` (the verification checks and the
validation cases, every solver of the plan) and hands it to :func:`execute` (here, one after
another) or to :func:`workbench.execution.cluster.execute_on_cluster` (Dask workers). A task never
raises: its :class:`TaskResult` says whether the run completed, was reused, failed (with the error) or was
skipped because the solver cannot run that case (the linear solver on a water column), so that the
plan always goes on to its report.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TextIO

from workbench.errors import InputError, RunFailed, WorkbenchError
from workbench.model.case import Case

from .progress import format_seconds
from .runner import run_case, run_directory_for


@dataclass(frozen=True)
class RunTask:
    case: Case
    solver: str
    overrides: dict[str, Any] = field(default_factory=dict)
    profile: str = "default"
    #: "validation" or "verification:<check name>"
    purpose: str = "validation"

    @property
    def label(self) -> str:
        return f"{self.case.name}/{self.solver}"


@dataclass
class TaskResult:
    task: RunTask
    #: complete | reused | failed | skipped
    status: str
    run_dir: Path | None = None
    wall_time_s: float | None = None
    elapsed_s: float = 0.0
    reason: str = ""
    #: where it ran: "" in this process, else the Dask worker's host and address
    worker: str = ""

    @property
    def ok(self) -> bool:
        return self.status in ("complete", "reused", "skipped")

    def row(self) -> dict[str, Any]:
        out = {"case": self.task.case.name, "solver": self.task.solver, "purpose": self.task.purpose,
               "profile": self.task.profile, "status": self.status, "elapsed_s": round(self.elapsed_s, 2)}
        if self.run_dir is not None:
            out["run_dir"] = str(self.run_dir)
        if self.wall_time_s is not None:
            out["wall_time_s"] = self.wall_time_s
        if self.reason:
            out["reason"] = self.reason
        if self.worker:
            out["worker"] = self.worker
        return out


def planned_run_dir(task: RunTask, runs_root: Path | None) -> tuple[Path | None, str]:
    """(where the task's run will be, "") or (None, why the solver will not run it)."""
    from workbench.solvers.registry import get_solver

    try:
        solver = get_solver(task.solver)
        solver.check_case(task.case)
        settings = solver.resolve_settings(task.case, task.overrides, task.profile)
    except WorkbenchError as err:
        return None, str(err)
    return run_directory_for(task.case, solver, settings, runs_root), ""


def run_task(task: RunTask, runs_root: Path | None = None, force: bool = False,
             show_progress: bool = True, observer: Callable | None = None,
             on_wait: Callable | None = None) -> TaskResult:
    """Run one task; every outcome, failure included, is a TaskResult (``observer``, ``on_wait``: see
    :func:`run_case`)."""
    t0 = time.perf_counter()
    try:
        outcome = run_case(task.case, task.solver, task.overrides, profile=task.profile, runs_root=runs_root,
                           force=force, show_progress=show_progress, observer=observer, on_wait=on_wait)
        result = TaskResult(task, "reused" if outcome.reused else "complete", outcome.path,
                            outcome.record.meta.get("wall_time_s"))
    except InputError as err:  # the solver cannot do this case (or these settings): say so, go on
        result = TaskResult(task, "skipped", reason=str(err))
    except RunFailed as err:
        result = TaskResult(task, "failed", err.run_dir, reason=str(err))
    except WorkbenchError as err:  # e.g. OpenFOAM missing: nothing was written
        result = TaskResult(task, "failed", reason=str(err))
    result.elapsed_s = time.perf_counter() - t0
    return result


@dataclass
class PlanProgress:
    """The plan's overall progress line: runs done / total, elapsed and ETA from the expected costs.

    Runs may finish in any order (Dask workers); ``workers`` runs go on at once, so the ETA is the
    remaining expected work shared among them, but never less than the longest remaining run
    (``remaining_of`` gives a running run's own estimate of what it has left).
    """

    expected: list[float | None]
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    done: int = 0
    start: float = field(default_factory=time.perf_counter)
    workers: int = 1
    #: the command whose plan it is (the line's prefix)
    command: str = "validate"
    _spent_known: float = 0.0
    _expected_known: float = 0.0
    _finished: set = field(default_factory=set)

    @property
    def speed(self) -> float:
        """What the finished runs took against what they were expected to take (the machine may be
        slower or faster than where the costs were recorded)."""
        return self._spent_known / self._expected_known if self._expected_known > 0 else 1.0

    def eta(self, remaining_of: Callable[[int], float | None] | None = None) -> tuple[float, int]:
        """(seconds left, runs left without any estimate)."""
        left, unknown = [], 0
        for i, e in enumerate(self.expected):
            if i in self._finished:
                continue
            own = remaining_of(i) if remaining_of is not None else None
            if own is not None:
                left.append(own)
            elif e is not None:
                left.append(e * self.speed)
            else:
                unknown += 1
        if not left:
            return 0.0, unknown
        return max(sum(left) / max(self.workers, 1), max(left)), unknown

    def finished(self, index: int, result: TaskResult, where: str = "",
                 remaining_of: Callable[[int], float | None] | None = None) -> None:
        self.done += 1
        self._finished.add(index)
        exp = self.expected[index]
        if exp is not None and result.status in ("complete", "failed"):
            self._spent_known += result.elapsed_s
            self._expected_known += exp
        elapsed = time.perf_counter() - self.start
        eta, unknown = self.eta(remaining_of)
        tail = f" (+{unknown} run(s) without a recorded cost)" if unknown else ""
        on = f" on {where}" if where else ""
        self.stream.write(f"{self.command}: [{self.done}/{len(self.expected)}] {result.task.label} ({result.task.purpose}) "
                          f"{result.status} in {format_seconds(result.elapsed_s)}{on}; elapsed "
                          f"{format_seconds(elapsed)}, ETA {format_seconds(eta)}{tail}\n")
        self.stream.flush()


def execute(tasks: list[RunTask], runs_root: Path | None = None, force: bool = False,
            expected: list[float | None] | None = None,
            on_result: Callable[[int, TaskResult], None] | None = None, command: str = "validate") -> list[TaskResult]:
    """Run the tasks one after another (each run draws its own progress line)."""
    progress = PlanProgress(expected or [None] * len(tasks), command=command)
    results = []
    for i, task in enumerate(tasks):
        result = run_task(task, runs_root, force)
        results.append(result)
        progress.finished(i, result)
        if on_result is not None:
            on_result(i, result)
    return results
