"""`workbench ensemble CASE --solver NAME --members N`: N members of one case and solver, and what
they say about the solver's own scatter.

Member 0 is the ordinary run (the plan's own, reused when it exists); member k >= 1 is the same run
with a negligible perturbation drawn from seed k (:mod:`workbench.solvers.perturbation`), an ordinary
run of its own key, so it is reused when asked again. The members run one after another, or as
tasks of a Dask cluster (``--jobs N`` / ``--scheduler ADDRESS``). Then it prints, per probe and
impact, the members' peaks (each member's own largest pressure in the impact), their spread and,
where the experiment has a register of repeated experiments, the members' percentiles in it and the
two-sample comparison (Mann-Whitney U, ratio of medians with a bootstrap interval).
"""

from __future__ import annotations

import sys
from pathlib import Path

from workbench.errors import InputError
from workbench.execution.plan import RunTask, execute
from workbench.solvers.base import MEMBER

#: the most members one command runs (a 2-core machine runs ~20 in the time of one fine run)
MAX_MEMBERS = 1000


def member_tasks(case, solver: str, members: int, profile: str, overrides: dict | None = None) -> list[RunTask]:
    """Members 0..members-1 of one case and solver as plan tasks (member 0 the ordinary run)."""
    base = dict(overrides or {})
    return [RunTask(case, solver, {**base, **({MEMBER: k} if k else {})}, profile, "ensemble" if k else "validation")
            for k in range(members)]


def check_members(members) -> None:
    if isinstance(members, bool) or not isinstance(members, int) or not 1 <= members <= MAX_MEMBERS:
        raise InputError(None, "--members", f"{members!r} is not a number of members", f"an integer 1 .. {MAX_MEMBERS}")


def ensemble(case_name: str, solver: str, members: int, profile: str = "default", runs_root: Path | None = None,
             overrides: dict | None = None, jobs: int | str = 1, scheduler: str | None = None, force: bool = False) -> int:
    from workbench.compare.case_compare import compare_case
    from workbench.model.case import load_case
    from workbench.solvers.registry import get_solver

    from workbench.execution.progress import format_seconds

    from .validate import check_execution, expected_costs

    check_members(members)
    check_execution(jobs, scheduler)
    case = load_case(case_name)
    the_solver = get_solver(solver)
    if members > 1 and the_solver.ensemble_perturbation is None:
        from workbench.solvers.registry import ensemble_solvers

        raise InputError(None, "--solver", f"solver {solver} defines no ensemble perturbation",
                         ", ".join(ensemble_solvers()) or "none")
    tasks = member_tasks(case, solver, members, profile, overrides)
    for task in tasks:  # bad settings are one line before anything runs
        the_solver.check_case(case)
        the_solver.resolve_settings(case, task.overrides, profile)
    print(f"ensemble: {case.name}/{solver}, {members} member(s) ({profile} profile); perturbation: "
          f"{the_solver.perturbation(case, the_solver.resolve_settings(case, tasks[-1].overrides, profile))}",
          file=sys.stderr)
    costs = expected_costs(tasks, runs_root, force)
    expected = [e for e, _ in costs]
    known = [e for e in expected if e is not None]
    print(f"ensemble: expected wall time {format_seconds(sum(known))} from recorded costs"
          + (f", plus {len(expected) - len(known)} run(s) with no recorded cost" if len(known) < len(expected) else ""),
          file=sys.stderr)
    from .validate import plan_workers

    jobs = plan_workers(jobs, scheduler, costs)
    if jobs > 1 or scheduler:
        from workbench.execution.cluster import execute_on_cluster

        results = execute_on_cluster(tasks, runs_root, force, expected, jobs=jobs, scheduler=scheduler,
                                     command="ensemble")
    else:
        results = execute(tasks, runs_root, force, expected, command="ensemble")
    failed = [r for r in results if r.status == "failed"]
    for r in failed:
        print(f"ensemble: failed: {r.task.label} member {r.task.overrides.get(MEMBER, 0)}: {r.reason}", file=sys.stderr)
    done = [r for r in results if r.run_dir is not None and r.status in ("complete", "reused")]
    if not done:
        return 1
    from workbench.rundir.directory import RunRecord

    ordinary = next((r for r in done if MEMBER not in r.task.overrides), done[0])
    cmp = compare_case(case, runs={solver: RunRecord(ordinary.run_dir)}, runs_root=runs_root)
    print("\n".join(summary_lines(cmp, solver)))
    return 1 if failed else 0


def summary_lines(cmp, solver: str) -> list[str]:
    """Per probe and impact: the members' peaks, spread, and the comparison with a register."""
    from workbench.compare.register_scores import ensemble_spread

    lines = []
    for pc in cmp.probes:
        members = pc.members.get(solver) or []
        own = pc.own_peaks.get(solver) or []
        if not own:
            continue
        runs = members or [{"member": 0, "impacts": own}]
        lines.append(f"{cmp.case.name} / {pc.probe}: {len(runs)} member(s) of {solver}"
                     + (f"; register {pc.register.name} ({pc.register.n_repetitions} repetitions)" if pc.register else ""))
        rows = {r["impact"]: r for r in pc.register_rows.get(solver, [])}
        for imp in own:
            k = imp["impact"]
            peaks = [next((i["peak"] for i in m["impacts"] if i["impact"] == k), float("nan")) for m in runs]
            shown = ", ".join("-" if p != p else f"{p:.0f}" for p in peaks)
            text = f"  impact {k}: peaks {shown} Pa"
            sp = ensemble_spread(peaks)
            if sp["n"] > 1 and sp.get("relative_spread") is not None:
                text += (f"; spread {sp['min']:.0f}-{sp['max']:.0f} Pa ({100 * sp['relative_spread']:.1f} % of the "
                         "median)")
            r = rows.get(k)
            if r is not None and r.get("percentile") is not None:
                text += (f"; member 0 at P{r['percentile']:.0f} of the register "
                         f"({'inside' if r['inside_band'] else 'OUTSIDE'} its central 95 %)")
                vs = (r.get("members") or {}).get("versus_register") or {}
                if "mann_whitney_p" in vs:
                    text += (f"; members vs register: Mann-Whitney p = {vs['mann_whitney_p']:.2g}, ratio of medians "
                             f"{vs['median_ratio']:.2f} [{vs['median_ratio_lo']:.2f}, {vs['median_ratio_hi']:.2f}]")
            lines.append(text)
    return lines or [f"{cmp.case.name}: no impacts to summarise"]
