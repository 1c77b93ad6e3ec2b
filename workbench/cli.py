"""The ``workbench`` command. Every subcommand has --help; user errors print one line and exit 2."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tomllib
from pathlib import Path

from . import __version__
from .errors import InputError, WorkbenchError


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def parse_set_options(items: list[str] | None) -> dict:
    """``--set key=value`` pairs; values are read as TOML (numbers, booleans, quoted strings) or text."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise InputError(None, "--set", f"{item!r} is not key=value", "key=value, e.g. --set courant=0.2")
        key, text = item.split("=", 1)
        key, text = key.strip(), text.strip()
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key] = value
    return out


def _runs_root(args) -> Path | None:
    return Path(args.runs) if getattr(args, "runs", None) else None


# --------------------------------------------------------------------------------------------
# commands
# --------------------------------------------------------------------------------------------


def cmd_cases(args) -> int:
    from .case import builtin_case_names, load_case

    for name in builtin_case_names():
        case = load_case(name)
        print(f"{name:12s} {case.description}")
    return 0


def cmd_show(args) -> int:
    from .show import describe_case

    print(describe_case(args.case))
    return 0


def cmd_run(args) -> int:
    from .case import load_case
    from .runner import run_case

    case = load_case(args.case)
    if args.end_time is not None:
        case = case.with_end_time(args.end_time)
    overrides = parse_set_options(args.set)
    if args.resolution is not None:
        overrides["resolution"] = args.resolution
    outcome = run_case(case, args.solver, overrides, profile=args.profile, runs_root=_runs_root(args),
                       force=args.force, show_progress=not args.quiet)
    if outcome.reused:
        print(f"reusing complete run (use --force to run again): {outcome.path}", file=sys.stderr)
    print(outcome.path)
    return 0


def cmd_runs(args) -> int:
    from .results import default_runs_root, find_runs

    root = _runs_root(args) or default_runs_root()
    runs = find_runs(root, case=args.case, solver=args.solver, complete_only=not args.all)
    if not runs:
        print(f"no runs under {root}")
        return 0
    for r in runs:
        m = r.meta
        print(f"{r.status:11s} {r.case_name:12s} {r.solver:16s} t_end={m['case'].get('end_time', '?'):<6} "
              f"wall={m.get('wall_time_s', '?')!s:>8}s  {r.path}")
    return 0


def cmd_doctor(args) -> int:
    from .doctor import report

    text, ok = report()
    print(text)
    return 0 if ok or not args.strict else 1


def cmd_install_openfoam(args) -> int:
    from .doctor import install_openfoam

    return install_openfoam(dry_run=args.dry_run)


def cmd_validate(args) -> int:
    from .validate import validate

    return validate(cases=args.cases, solvers=args.solvers, profile=args.profile, runs_root=_runs_root(args),
                    report_dir=Path(args.report) if args.report else None, force=args.force)


def cmd_report(args) -> int:
    from .case import builtin_case_names, load_case
    from .report import build_report

    cases = [load_case(c) for c in (args.cases or builtin_case_names())]
    res = build_report(cases, Path(args.out), runs_root=_runs_root(args), update_baseline=args.update_baseline,
                       record=not args.no_history)
    print(res.html)
    print(res.pdf)
    for r in res.regressions:
        print(f"regression: {r}", file=sys.stderr)
    return 1 if res.regressions and args.strict else 0


def cmd_bench(args) -> int:
    from .bench import bench

    return bench(args.solver, case_name=args.case, end_time=args.end_time, resolution=args.resolution,
                 overrides=parse_set_options(args.set), json_out=Path(args.json) if args.json else None)


# --------------------------------------------------------------------------------------------
# parser
# --------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    from .solver import PROFILES

    p = argparse.ArgumentParser(
        prog="workbench",
        description="Sloshing validation workbench: run one case through MPS, level-set and OpenFOAM "
                    "solvers and compare them with experiment.")
    p.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    s = sub.add_parser("cases", help="list the built-in cases")
    s.set_defaults(func=cmd_cases)

    s = sub.add_parser("show", help="show a case with every resolved parameter, natural periods and assumptions")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("run", help="run a case with one solver (prints the run directory)")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.add_argument("--solver", required=True, help="solver name (see `workbench doctor` for the list)")
    s.add_argument("--end-time", type=float, help="simulated time in s (default: the case's run.end_time)")
    s.add_argument("--resolution", type=float,
                   help="particle spacing / cell size in m (default: the solver's default for the profile)")
    s.add_argument("--profile", choices=PROFILES, default="default", help="settings profile (quick = coarse)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one solver setting (repeatable)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--force", action="store_true", help="run again even if a complete run with this key exists")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("runs", help="list run directories")
    s.add_argument("--case")
    s.add_argument("--solver")
    s.add_argument("--all", action="store_true", help="also failed and interrupted runs")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.set_defaults(func=cmd_runs)

    s = sub.add_parser("doctor", help="what is installed: OpenFOAM, numba, threads, pyamg, ...")
    s.add_argument("--strict", action="store_true", help="exit 1 when something required is missing")
    s.set_defaults(func=cmd_doctor)

    s = sub.add_parser("install-openfoam", help="apt-get install -y openfoam (as root; otherwise prints the command)")
    s.add_argument("--dry-run", action="store_true", help="only print what would be done")
    s.set_defaults(func=cmd_install_openfoam)

    s = sub.add_parser("validate", help="run the validation plan over the cases and build the report")
    s.add_argument("--cases", nargs="+", help="cases to validate (default: every built-in case)")
    s.add_argument("--solvers", nargs="+", help="solvers to run (default: the whole plan)")
    s.add_argument("--profile", choices=PROFILES, default="default")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--report", help="report folder (default: reports/latest)")
    s.add_argument("--force", action="store_true", help="re-run even where complete runs exist")
    s.set_defaults(func=cmd_validate)

    s = sub.add_parser("report", help="compare the newest complete runs with experiment and build HTML + PDF")
    s.add_argument("--cases", nargs="+", help="cases to report (default: every built-in case)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--out", default=str(Path("reports") / "latest"), help="report folder (default: reports/latest)")
    s.add_argument("--update-baseline", action="store_true",
                   help="accept the current figures as reports/baselines/<case>.json")
    s.add_argument("--no-history", action="store_true", help="do not record the figures in reports/history")
    s.add_argument("--strict", action="store_true", help="exit 1 when a metric regressed against its baseline")
    s.set_defaults(func=cmd_report)

    s = sub.add_parser("bench", help="benchmark a solver on a case (default: case1, 1 s simulated)")
    s.add_argument("solver")
    s.add_argument("--case", default="case1")
    s.add_argument("--end-time", type=float, default=1.0)
    s.add_argument("--resolution", type=float)
    s.add_argument("--set", action="append", metavar="KEY=VALUE")
    s.add_argument("--json", help="also write the figures to this JSON file")
    s.set_defaults(func=cmd_bench)

    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except WorkbenchError as err:
        print(f"workbench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("workbench: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
