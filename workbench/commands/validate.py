"""`workbench validate`: the verification checks and the validation cases through every solver of the
plan, then the comparison and the report. It always ends with a report.

What it does, in order:

1. checks its inputs (cases, solvers, profile, thread setting): a bad one is one line and exit 2,
   before anything runs;
2. prints the plan: every run (verification check or validation case x solver), whether its
   complete run exists and will be reused, and its expected wall time from the recorded costs of
   earlier runs on this machine (``reports/history/run_costs.csv``), with the total;
3. runs the plan, one run after another, with each run's own progress line and an overall line
   (runs done / total, elapsed, ETA) after each; a failed run is recorded and the plan goes on.
   With ``jobs`` > 1 the runs are tasks of a local Dask cluster of that many worker processes
   (``auto``: one per idle core),
   with ``scheduler`` of an existing Dask cluster (:mod:`workbench.execution.cluster`): a line per
   run started and ended (with its worker), and a status line of the runs going on;
4. measures the verification checks (``verification.json``), compares every case with its
   experiment or reference solver, and writes the report (HTML, PDF, metrics), the metrics history
   and the run costs.

Exit status: 0 when every run completed (or was reused, or does not apply to its solver), no tracked
metric regressed beyond its tolerance against the baseline of the same profile, and no verification
check that passed at that baseline fails now; 1 otherwise (the report says which); 2 for a user error
before anything ran; 130 when interrupted (the report then covers what had finished). A verification
check that fails, but also failed at the baseline, does not change the exit status: the report shows
it as a red row.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.errors import InputError
from workbench.execution.costs import COSTS_FILE, expected_wall_time, load_costs, record_costs
from workbench.execution.plan import RunTask, TaskResult, execute, planned_run_dir
from workbench.execution.progress import format_seconds
from workbench.files import atomic_write_json
from workbench.model.case import builtin_case_names, load_case
from workbench.rundir.directory import RunRecord, is_complete
from workbench.solvers.base import PROFILES
from workbench.solvers.registry import plan_solvers

DEFAULT_REPORT_DIR = Path("reports") / "latest"


@dataclass(frozen=True)
class PlanEntry:
    solver: str
    overrides: dict[str, Any] = field(default_factory=dict)


def validation_plan() -> list[PlanEntry]:
    """Every solver the validation runs, in order (from each solver's ``plan_order``)."""
    return [PlanEntry(name) for name in plan_solvers()]


#: `validate --convergence`: the grid-convergence study of this solver on every case of the plan that
#: has an experiment (the issue's choice: the level set on spheric10), on the plan's own grid and two
#: coarser ones (refinement ratio 1.5), so that the reported run's numerical uncertainty is known
#: the studied solvers: the in-house grid solver, the in-house particle reference and interFoam, the
#: reference whose u_num the V&V 20 table needs most
CONVERGENCE_SOLVERS = ("levelset", "mps-enhanced", "openfoam")
CONVERGENCE_RATIOS = (2.25, 1.5, 1.0)


def convergence_grids(case, profile: str, solver: str) -> list[float]:
    """The three spacings of a convergence study of ``solver`` on ``case``: coarse to fine, the finest
    the solver's own for the profile (the plan's run)."""
    from workbench.solvers.registry import get_solver

    fine = float(get_solver(solver).default_settings(case, profile)["resolution"])
    return [round(fine * r, 9) if r != 1.0 else fine for r in CONVERGENCE_RATIOS]


def build_tasks(case_names: list[str], solvers: list[str], profile: str, verification: bool = True,
                convergence: bool = False, ensemble: int = 1) -> list[RunTask]:
    """The plan's runs: the verification checks first (small and quick), then the validation cases,
    then the members 1..N-1 of the ensembles (``ensemble`` = N), then the coarser grids of the
    convergence studies (with ``convergence``); both on every case with an experiment."""
    from workbench.solvers.base import MEMBER
    from workbench.solvers.registry import get_solver
    from workbench.verification import verification_tasks

    tasks = verification_tasks(solvers, profile) if verification else []
    members, studies = [], []
    for name in case_names:
        case = load_case(name)
        for solver in solvers:
            tasks.append(RunTask(case, solver, {}, profile, "validation"))
        if case.experiment.source is None:
            continue
        for solver in solvers:
            if ensemble > 1 and get_solver(solver).ensemble_perturbation is not None:
                members += [RunTask(case, solver, {MEMBER: k}, profile, "ensemble") for k in range(1, ensemble)]
            if convergence and solver in CONVERGENCE_SOLVERS:
                studies += [RunTask(case, solver, {"resolution": h}, profile, "convergence")
                            for h in convergence_grids(case, profile, solver)[:-1]]
    return tasks + members + studies


def write_convergence_studies(tasks: list[RunTask], runs_root: Path | None, profile: str) -> list[str]:
    """The studies of the plan's convergence tasks, from their (now complete) runs; problems as lines."""
    from workbench.compare.convergence import run_convergence_study
    from workbench.errors import WorkbenchError
    from workbench.report.figures import convergence_figure

    problems = []
    studied = {(t.case.name, t.solver): t.case for t in tasks if t.purpose == "convergence"}
    for (_, solver), case in studied.items():
        try:
            path = run_convergence_study(case, solver, convergence_grids(case, profile, solver), runs_root,
                                         profile, show_progress=False, draw=convergence_figure)
            print(f"validate: convergence study of {case.name}/{solver}: {path}", file=sys.stderr)
        except WorkbenchError as err:
            problems.append(f"convergence study of {case.name}/{solver}: {err}")
    return problems


def _shortened(reason: str, case_path: str, width: int = 110) -> str:
    """A refusal for the plan's one line: without the case file's path (the line names the case), cut
    at a word with an ellipsis."""
    if case_path and reason.startswith(case_path + ": "):
        reason = reason[len(case_path) + 2:]
    if len(reason) <= width:
        return reason
    return reason[:width].rsplit(" ", 1)[0] + " ..."


def _kin(solver_name: str) -> tuple[str, ...]:
    """The solvers of the same solver package (``mps``, ``mps-traditional``, ``mps-enhanced``): a
    scheme never run yet is estimated from its siblings' recorded costs."""
    from workbench.solvers.registry import solver_table

    table = solver_table()
    package = table[solver_name].cls.__module__.rsplit(".", 1)[0]
    if not package.startswith("workbench.solvers."):  # an outside solver (a description, a plugin) has no kin
        return (solver_name,)
    return tuple(name for name, entry in table.items() if entry.cls.__module__.rsplit(".", 1)[0] == package)


def expected_costs(tasks: list[RunTask], runs_root: Path | None, force: bool,
                   costs_file: Path = COSTS_FILE) -> list[tuple[float | None, str]]:
    costs = load_costs(costs_file)
    out = []
    for task in tasks:
        path, why_not = planned_run_dir(task, runs_root)
        if path is None:
            out.append((0.0, f"will not run: {_shortened(why_not, str(task.case.path or ''))}"))
            continue
        if not force and is_complete(path):
            out.append((0.0, "complete run exists: reused"))
            continue
        from workbench.solvers.registry import get_solver

        solver = get_solver(task.solver)
        settings = solver.resolve_settings(task.case, task.overrides, task.profile)
        out.append(expected_wall_time(costs, task.case.name, task.case.content_hash(), task.solver, task.profile,
                                      settings.get("resolution"), elements=solver.element_count(task.case, settings),
                                      end_time=task.case.run.end_time, kin=_kin(task.solver)))
    return out


def runs_to_make(expected: list[tuple[float | None, str]]) -> int:
    """How many of the plan's runs will run (not reused, not inapplicable)."""
    return sum(1 for _, source in expected if not source.startswith(("complete run exists", "will not run")))


def plan_workers(jobs: int | str, scheduler: str | None, expected: list[tuple[float | None, str]]) -> int:
    """The local workers for these runs (1: here, no local cluster; with ``scheduler`` its workers run them)."""
    from workbench.execution.cluster import local_workers

    return 1 if scheduler else local_workers(jobs, runs_to_make(expected))


def where_it_runs(workers: int, jobs: int | str, scheduler: str | None) -> str:
    """The plan's line saying where its runs go."""
    from workbench.execution.cluster import AUTO

    if scheduler:
        return f"on the Dask cluster {scheduler}"
    if workers > 1:
        why = " (--jobs auto: one per idle core; --jobs 1 runs them one after another here)" if jobs == AUTO else ""
        return f"on {workers} local worker processes{why}"
    why = " (--jobs auto: one idle core or one run to make)" if jobs == AUTO else ""
    return f"one run after another in this process{why}"


def print_plan(tasks: list[RunTask], expected: list[tuple[float | None, str]], profile: str, stream=None,
               where: str = "") -> None:
    stream = stream or sys.stderr
    n_ver = sum(t.purpose.startswith("verification") for t in tasks)
    stream.write(f"validate: plan for profile {profile!r}: {len(tasks)} runs ({n_ver} verification, "
                 f"{len(tasks) - n_ver} validation)\n")
    for i, (task, (sec, source)) in enumerate(zip(tasks, expected), start=1):
        cost = "unknown" if sec is None else format_seconds(sec)
        stream.write(f"  [{i:2d}] {task.purpose:26s} {task.case.name:22s} {task.solver:16s} {cost:>8s}  ({source})\n")
    known = [s for s, _ in expected if s is not None]
    unknown = sum(1 for s, _ in expected if s is None)
    stream.write(f"validate: expected wall time {format_seconds(sum(known))} on this machine from recorded costs"
                 + (f", plus {unknown} run(s) with no recorded cost (first run of that case and solver)" if unknown else "")
                 + ("" if not where else f"; {where}") + "\n")
    from workbench.solvers.registry import get_solver

    if any(t.purpose.startswith("verification:") and get_solver(t.solver).chaotic for t in tasks):
        from workbench.verification import UNDECIDED_FACTOR, VERIFICATION_MEMBERS

        stream.write(f"validate: a verification check that one run of a chaotic solver leaves undecided (within a "
                     f"factor {UNDECIDED_FACTOR:g} of its bound) gets {VERIFICATION_MEMBERS - 1} more ensemble members "
                     "after the plan\n")
    stream.flush()


def check_execution(jobs: int | str, scheduler: str | None) -> None:
    """--jobs N (a positive integer) or auto, or --scheduler ADDRESS (with --jobs auto or 1), not both."""
    from workbench.execution.cluster import AUTO, parse_jobs

    jobs = parse_jobs(jobs)
    if scheduler:
        if jobs not in (1, AUTO):
            raise InputError(None, "--jobs", "--jobs starts a local cluster; with --scheduler the cluster's "
                             "workers run the plan", "--jobs N or --scheduler ADDRESS")
        from workbench.execution.cluster import check_scheduler_address

        check_scheduler_address(scheduler)


def validate(cases: list[str] | None = None, solvers: list[str] | None = None, profile: str = "default",
             runs_root: Path | None = None, report_dir: Path | None = None, force: bool = False,
             verification: bool = True, update_baseline: bool = False, dry_run: bool = False,
             history_dir: Path | None = None, baseline_dir: Path | None = None, jobs: int | str = 1,
             scheduler: str | None = None, convergence: bool = False, ensemble: int = 1) -> int:
    from workbench.solvers.threads import thread_count

    if profile not in PROFILES:
        raise InputError(None, "--profile", f"unknown profile {profile!r}", " | ".join(PROFILES))
    check_execution(jobs, scheduler)
    if isinstance(ensemble, bool) or not isinstance(ensemble, int) or not 1 <= ensemble <= 1000:
        raise InputError(None, "--ensemble", f"{ensemble!r} is not a number of members", "an integer 1 .. 1000")
    case_names = cases or builtin_case_names()
    for name in case_names:  # a bad case file or experiment source is a user error before anything runs
        case = load_case(name)
        if case.experiment.source is not None:
            from workbench.experiment import experiment_for_case

            experiment_for_case(case)
    full_plan = [e.solver for e in validation_plan()]
    from workbench.solvers.registry import unavailable_solvers

    unavailable = unavailable_solvers()  # described solvers whose modules are missing: say how to install
    if solvers:
        for s in solvers:
            if s in unavailable:
                raise InputError(None, "--solvers", f"{s} {unavailable[s]}")
        unknown = [s for s in solvers if s not in full_plan]
        if unknown:
            raise InputError(None, "--solvers", f"not in the validation plan: {', '.join(unknown)}",
                             ", ".join(full_plan))
    chosen = [s for s in full_plan if not solvers or s in solvers]
    thread_count()  # a bad WORKBENCH_THREADS is refused here, not once per run
    report_dir = Path(report_dir or DEFAULT_REPORT_DIR)

    tasks = build_tasks(case_names, chosen, profile, verification, convergence, ensemble)
    expected = expected_costs(tasks, runs_root, force)
    workers = plan_workers(jobs, scheduler, expected)
    print_plan(tasks, expected, profile, where=where_it_runs(workers, jobs, scheduler))
    for name, why in unavailable.items():
        print(f"validate: {name} is not in the plan: {why}", file=sys.stderr)
    if dry_run:
        return 0

    t0 = time.perf_counter()
    results, interrupted = _execute(tasks, [e for e, _ in expected], runs_root, force, workers, scheduler)
    if not interrupted and verification:
        # second pass: members of the checks that a chaotic solver's one run left undecided
        from workbench.verification import undecided_member_tasks

        more = undecided_member_tasks(results)
        if more:
            print_undecided(more)
            tasks = tasks + more
            expected_more = expected_costs(more, runs_root, force)
            extra, interrupted = _execute(more, [e for e, _ in expected_more], runs_root, force,
                                          plan_workers(jobs, scheduler, expected_more), scheduler)
            results = results + extra
    problems = [] if interrupted else write_convergence_studies(tasks, runs_root, profile)
    return _finish(results, tasks, case_names, chosen, profile, runs_root, report_dir, update_baseline,
                   interrupted, time.perf_counter() - t0, history_dir, baseline_dir, problems)


def _execute(tasks: list[RunTask], costs: list, runs_root: Path | None, force: bool, jobs: int,
             scheduler: str | None) -> tuple[list[TaskResult], bool]:
    """(results, interrupted): the tasks run here (``jobs`` 1) or on a Dask cluster (a local one of
    ``jobs`` workers, or ``scheduler``'s); on Ctrl-C the results so far."""
    done: list[tuple[int, TaskResult]] = []
    try:
        if jobs > 1 or scheduler:
            from workbench.execution.cluster import execute_on_cluster

            return execute_on_cluster(tasks, runs_root, force, costs, on_result=lambda i, r: done.append((i, r)),
                                      jobs=jobs, scheduler=scheduler), False
        return execute(tasks, runs_root, force, costs, on_result=lambda i, r: done.append((i, r))), False
    except KeyboardInterrupt:
        print(f"validate: interrupted after {len(done)} of {len(tasks)} runs; building the report of what "
              "finished", file=sys.stderr)
        return [r for _, r in sorted(done, key=lambda item: item[0])], True


def print_undecided(tasks: list[RunTask], stream=None) -> None:
    """One line per verification check that one run left undecided, before its members run."""
    from workbench.verification import UNDECIDED_FACTOR, VERIFICATION_MEMBERS

    stream = stream or sys.stderr
    checks = list(dict.fromkeys((t.purpose.split(":", 1)[1], t.solver) for t in tasks))
    stream.write(f"validate: {len(checks)} verification check(s) undecided by one run of a chaotic solver (value "
                 f"within a factor {UNDECIDED_FACTOR:g} of the bound): {VERIFICATION_MEMBERS - 1} more ensemble "
                 f"members of each, {len(tasks)} runs\n")
    for name, solver in checks:
        stream.write(f"validate:   {name} / {solver}\n")


def _finish(results: list[TaskResult], tasks: list[RunTask], case_names: list[str], solvers: list[str], profile: str,
            runs_root: Path | None, report_dir: Path, update_baseline: bool, interrupted: bool, wall: float,
            history_dir: Path | None, baseline_dir: Path | None, problems: list[str] | None = None) -> int:
    """The steps after the runs, each its own function, then the exit status."""
    from workbench.files import records_dir
    from workbench.verification import verification_rows

    # the records' folder read now, not at import: $WORKBENCH_RECORDS as it stands for this call
    history_dir = Path(history_dir) if history_dir else records_dir() / "history"
    baseline_dir = Path(baseline_dir) if baseline_dir else records_dir() / "baselines"
    problems = problems or []
    failures = [r for r in results if r.status == "failed"]
    rows = verification_rows(results)
    _record(results, rows, profile, history_dir)
    _write_run_lists(results, rows, profile, report_dir, interrupted, wall)
    res = _report(case_names, rows, failures, problems, profile, runs_root, report_dir, update_baseline,
                  history_dir, baseline_dir)
    _print_summary(results, tasks, rows, failures, problems, res, wall)
    return exit_status(interrupted, failures, problems, res.regressions)


def _record(results: list[TaskResult], rows: list[dict], profile: str, history_dir: Path) -> None:
    """The wall time of every new run (for the next plan's expected time) and every verification value."""
    from workbench.report.history import record_verification_history

    fresh = [RunRecord(r.run_dir) for r in results if r.status == "complete" and r.run_dir is not None]
    record_costs(fresh, Path(history_dir) / COSTS_FILE.name)
    if rows:
        record_verification_history(rows, profile, Path(history_dir))


def _write_run_lists(results: list[TaskResult], rows: list[dict], profile: str, report_dir: Path,
                     interrupted: bool, wall: float) -> None:
    """verification.json and validation_runs.json beside the report."""
    report_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(report_dir / "verification.json", {"profile": profile, "rows": rows})
    atomic_write_json(report_dir / "validation_runs.json",
                      {"profile": profile, "interrupted": interrupted, "wall_time_s": round(wall, 1),
                       "runs": [r.row() for r in results]})


def _report(case_names: list[str], rows: list[dict], failures: list[TaskResult], problems: list[str], profile: str,
            runs_root: Path | None, report_dir: Path, update_baseline: bool, history_dir: Path | None,
            baseline_dir: Path):
    """The report, with the verification regressions against the baseline (and the new baseline when asked)."""
    from workbench.report import build_report
    from workbench.report.history import check_verification_baseline, write_verification_baseline

    failed_rows = [r.row() for r in failures] + [{"case": "-", "solver": line.split(":", 1)[0].rsplit("/", 1)[-1],
                                                  "purpose": "convergence", "reason": line} for line in problems]
    res = build_report([load_case(n) for n in case_names], report_dir, runs_root=runs_root, profile=profile,
                       verification=rows, extra_regressions=check_verification_baseline(rows, profile, baseline_dir),
                       failed_runs=failed_rows, update_baseline=update_baseline, history_dir=history_dir,
                       baseline_dir=baseline_dir)
    if update_baseline:
        write_verification_baseline(rows, profile, baseline_dir)
    return res


def _print_summary(results: list[TaskResult], tasks: list[RunTask], rows: list[dict], failures: list[TaskResult],
                   problems: list[str], res, wall: float) -> None:
    passed = sum(1 for r in rows if r["passed"])
    applicable = sum(1 for r in rows if r["passed"] is not None)
    print(f"validate: {len(results)} of {len(tasks)} runs in {format_seconds(wall)}: "
          f"{sum(r.status == 'complete' for r in results)} run, {sum(r.status == 'reused' for r in results)} reused, "
          f"{sum(r.status == 'skipped' for r in results)} not applicable, {len(failures)} failed; "
          f"verification {passed} of {applicable} checks passed")
    for r in failures:
        print(f"validate: failed: {r.task.label} ({r.task.purpose}): {r.reason}", file=sys.stderr)
    for line in problems:
        print(f"validate: failed: {line}", file=sys.stderr)
    for r in res.regressions:
        print(f"validate: regression: {r}", file=sys.stderr)
    print(f"validate: report {res.html} and {res.pdf}")


def exit_status(interrupted: bool, failures: list, problems: list[str], regressions: list[str]) -> int:
    """130 when interrupted, 1 when a run or a study failed or something regressed, else 0."""
    if interrupted:
        return 130
    return 1 if failures or problems or regressions else 0
