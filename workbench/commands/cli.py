"""The ``workbench`` command. Every subcommand has --help; user errors print one line and exit 2."""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from pathlib import Path

from workbench import __version__
from workbench.errors import InputError, WorkbenchError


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
        except (tomllib.TOMLDecodeError, RecursionError):
            value = text
        out[key] = value
    return out


def _runs_root(args) -> Path | None:
    return Path(args.runs) if getattr(args, "runs", None) else None


# --------------------------------------------------------------------------------------------
# commands
# --------------------------------------------------------------------------------------------


def cmd_cases(args) -> int:
    from workbench.model.case import builtin_case_names, load_case

    for name in builtin_case_names():
        case = load_case(name)
        print(f"{name:12s} {case.description}")
    return 0


def cmd_show(args) -> int:
    from workbench.experiment import experiment_for_case
    from workbench.model.case import load_case

    from .show import describe_case

    print(describe_case(args.case))
    case = load_case(args.case)
    if case.experiment.source is not None:
        experiment_for_case(case)  # a source that cannot be loaded: the one-line error, exit 2
    return 0


def cmd_run(args) -> int:
    from workbench.model.case import load_case
    from workbench.execution.runner import run_case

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


def cmd_settings(args) -> int:
    from .settings import generated_table, settings_listing, write_docs_tables

    if args.write_docs:
        for path in args.write_docs:
            names = write_docs_tables(Path(path))
            print(f"{path}: settings tables of {', '.join(names)} written from the code")
        return 0
    if args.solver is None:
        raise InputError(None, "SOLVER", "no solver named", "a solver name (workbench doctor lists them)")
    if args.markdown:
        print(generated_table(args.solver))
        return 0
    case = None
    if args.case:
        from workbench.model.case import load_case

        case = load_case(args.case)
    print(settings_listing(args.solver, case, args.profile))
    return 0


def cmd_runs(args) -> int:
    from workbench.rundir.directory import default_runs_root, find_runs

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


def cmd_import(args) -> int:
    from workbench.model.case import load_case
    from workbench.execution.imported import ImportProblems, import_run

    case = load_case(args.case)
    if args.end_time is not None:
        case = case.with_end_time(args.end_time)
    try:
        surfaces = Path(args.surfaces) if args.surfaces else None
        record, existed = import_run(case, args.solver, Path(args.probes), surfaces, args.note or "", _runs_root(args),
                                     args.profile)
    except ImportProblems as err:  # every problem on its own line, nothing written
        for line in err.problems:
            print(f"workbench: error: {line}", file=sys.stderr)
        return 2
    if existed:
        print(f"this file was imported before (same sha256): {record.path}", file=sys.stderr)
    print(record.path)
    return 0


def cmd_doctor(args) -> int:
    from .doctor import report

    text, ok = report()
    print(text)
    return 0 if ok or not args.strict else 1


def cmd_install_openfoam(args) -> int:
    from .doctor import install_openfoam

    return install_openfoam(dry_run=args.dry_run)


def _jobs(text: str | None) -> int | str:
    """--jobs N or auto; not given: $WORKBENCH_JOBS, else 1."""
    from workbench.execution.cluster import JOBS_ENV, default_jobs, parse_jobs

    if text is None:
        return parse_jobs(default_jobs(), key=f"${JOBS_ENV}")
    return parse_jobs(text)


def cmd_validate(args) -> int:
    from .validate import validate

    from workbench.solvers.registry import solver_name_of

    solvers = [solver_name_of(s) for s in args.solvers] if args.solvers else None
    return validate(cases=args.cases, solvers=solvers, profile=args.profile, runs_root=_runs_root(args),
                    report_dir=Path(args.report) if args.report else None, force=args.force,
                    verification=not args.no_verification, update_baseline=args.update_baseline,
                    dry_run=args.dry_run, jobs=_jobs(args.jobs), scheduler=args.scheduler,
                    convergence=args.convergence, ensemble=_members(args.ensemble))


def _members(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise InputError(None, "--ensemble", f"{text!r} is not a number of members", "an integer >= 1") from None


def cmd_report(args) -> int:
    from workbench.model.case import builtin_case_names, load_case
    from workbench.report import build_report
    from workbench.report.history import check_verification_baseline, write_verification_baseline
    from workbench.verification import rows_from_runs

    cases = [load_case(c) for c in (args.cases or builtin_case_names())]
    rows = rows_from_runs(_runs_root(args), args.profile)
    res = build_report(cases, Path(args.out), runs_root=_runs_root(args), profile=args.profile, verification=rows,
                       extra_regressions=check_verification_baseline(rows, args.profile),
                       update_baseline=args.update_baseline, record=not args.no_history)
    if args.update_baseline and rows:
        write_verification_baseline(rows, args.profile)
    print(res.html)
    print(res.pdf)
    for r in res.regressions:
        print(f"regression: {r}", file=sys.stderr)
    return 1 if res.regressions and args.strict else 0


def cmd_convergence(args) -> int:
    from .convergence import convergence

    return convergence(args.case, args.solver, args.resolutions, profile=args.profile, runs_root=_runs_root(args),
                       force=args.force, end_time=args.end_time, overrides=parse_set_options(args.set),
                       quiet=args.quiet)


def cmd_ensemble(args) -> int:
    from .ensemble import ensemble

    return ensemble(args.case, args.solver, args.members, profile=args.profile, runs_root=_runs_root(args),
                    overrides=parse_set_options(args.set), jobs=_jobs(args.jobs), scheduler=args.scheduler,
                    force=args.force)


def cmd_digitise(args) -> int:
    from workbench.experiment.digitise import digitise, list_colours, load_image

    if args.list_colours:
        for colour, count in list_colours(load_image(args.image)):
            print(f"{colour}  {count} px")
        return 0
    if not args.probe:
        raise InputError(None, "--probe", "missing", "the name of the case probe the curve measures, e.g. P1")
    r = digitise(args.image, x_cal=args.x_cal, y_cal=args.y_cal, x_log=args.x_log, y_log=args.y_log,
                 colour=args.colour, tolerance=args.tolerance, pick=args.pick, line_width=args.line_width,
                 region=args.region, exclude=args.exclude or (), link=args.link, min_span=args.min_span,
                 extrema=not args.no_extrema_correction, drop_occluded=not args.keep_occluded,
                 points=args.points, points_file=args.points_file, probe=args.probe, name=args.name,
                 out=args.out, t_unit=args.t_unit, p_unit=args.p_unit, time_offset=args.time_offset,
                 force=args.force)
    print(f"{len(r.t)} points, t {r.t[0]:.6g} .. {r.t[-1]:.6g} {args.t_unit}, "
          f"{args.probe} {r.value.min():.6g} .. {r.value.max():.6g} {args.p_unit} ({r.method})")
    print(f"curve:   {r.csv}")
    print(f"overlay: {r.overlay}  (check the points by eye)")
    print(f"source:  {r.source_toml} ({r.source_written}; fill in every TODO before use)")
    return 0


def cmd_experiment_check(args) -> int:
    from workbench.experiment import compare_stored_peaks, load_experiment

    src = load_experiment(args.folder)
    print("\n".join(src.summary_lines()))
    problems = compare_stored_peaks(src) if src.peaks is not None else []
    for p in problems:
        print(f"peaks mismatch: {p}", file=sys.stderr)
    if problems:
        return 1
    print("ok" + (": stored peaks match a fresh detection" if src.peaks is not None and "curve" in src.peak_settings
                  else ""))
    return 0


def cmd_experiment_peaks(args) -> int:
    from workbench.signals.peaks import describe_criteria
    from workbench.experiment.source import detect_source_peaks, load_experiment, write_peaks

    src = load_experiment(args.folder, peaks_file_required=False)
    if "peaks" not in src.meta:
        raise InputError(src.folder / "source.toml", "peaks", "missing",
                         '[peaks] with file = "peaks.csv", curve = "<curve name>", how = "..."')
    peaks = detect_source_peaks(src)
    for name, attrs in peaks.attrs["criteria"].items():
        print(f"{name}: {describe_criteria(attrs)}")
    print(peaks.to_string(index=False))
    if args.write:
        print(f"written: {write_peaks(src, peaks)}")
    return 0


def cmd_bench(args) -> int:
    from .bench import bench

    return bench(args.solver, case_name=args.case, end_time=args.end_time, resolution=args.resolution,
                 overrides=parse_set_options(args.set), json_out=Path(args.json) if args.json else None)


# --------------------------------------------------------------------------------------------
# parser
# --------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    from workbench.solvers.base import PROFILES

    p = argparse.ArgumentParser(
        prog="workbench",
        description="Sloshing validation workbench: run one case through MPS, level-set and OpenFOAM "
                    "solvers and compare them with experiment.")
    p.add_argument("--version", action="version", version=f"workbench {__version__}")
    p.add_argument("--data-dir", action="append", metavar="DIR",
                   help="a folder besides the case file's own that motion tables ([motion] table) and experiment "
                        "sources ([experiment] source) may be read from (repeatable; also "
                        "WORKBENCH_DATA_DIRS, folders separated by ':'). Without it a path in a case file that "
                        "leads out of the case file's folder (absolute, '..', a symbolic link) is refused; give it "
                        "before the command: workbench --data-dir DIR show CASE")
    p.add_argument("--solver-dir", action="append", metavar="DIR",
                   help="a folder of solver description files (*.toml, docs/outside-solvers.md), or one such file, "
                        "whose solvers join the table (repeatable; also WORKBENCH_SOLVER_DIRS, separated by ':'); "
                        "give it before the command: workbench --solver-dir DIR validate")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    s = sub.add_parser("cases", help="list the built-in cases")
    s.set_defaults(func=cmd_cases)

    s = sub.add_parser("show", help="show a case with every resolved parameter, natural periods and assumptions")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("run", help="run a case with one solver (prints the run directory)")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.add_argument("--solver", required=True,
                   help="solver name (see `workbench doctor` for the list) or the path of a solver description "
                        "file (docs/outside-solvers.md)")
    s.add_argument("--end-time", type=float, help="simulated time in s (default: the case's run.end_time)")
    s.add_argument("--resolution", type=float,
                   help="particle spacing / cell size in m (default: the solver's default for the profile)")
    s.add_argument("--profile", choices=PROFILES, default="default", help="settings profile (quick = coarse)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one solver setting (repeatable; `workbench settings SOLVER` lists them)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--force", action="store_true", help="run again even if a complete run with this key exists")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("settings", help="list a solver's settings: type, default, allowed values, unit, help")
    s.add_argument("solver", nargs="?", help="solver name (workbench doctor lists them)")
    s.add_argument("--case", help="show the defaults resolved for this case (built-in name or .toml path)")
    s.add_argument("--profile", choices=PROFILES, default="default", help="settings profile of the defaults shown")
    s.add_argument("--markdown", action="store_true", help="the table as Markdown (as in the docs)")
    s.add_argument("--write-docs", nargs="+", metavar="FILE",
                   help="rewrite the settings tables of these docs (between <!-- settings: NAME --> and "
                        "<!-- /settings -->) from the code")
    s.set_defaults(func=cmd_settings)

    s = sub.add_parser(
        "import", help="turn results computed elsewhere (probes.csv, surfaces) into a run directory",
        description="Checks the probes file against the case (columns = t and the case's probes, numbers, time "
                    "range 0 .. end time; every problem one line, exit 2, nothing written), resamples it onto the "
                    "case's sample times and writes a complete run directory with its provenance (sha256, import "
                    "time, note). The run is compared and reported like any run, marked imported.")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.add_argument("--solver", required=True, help="the name the run is reported under, e.g. starccm")
    s.add_argument("--probes", required=True, help="the probes CSV: column t (s) then one column per probe (Pa)")
    s.add_argument("--surfaces", help="a folder of surface_t{t:.4f}.csv files (columns t, polyline, x, y)")
    s.add_argument("--note", help="what the results are (code, mesh, machine): kept in meta.json and shown")
    s.add_argument("--end-time", type=float,
                   help="the case run to this end time (default: the case's run.end_time); the record must reach it")
    s.add_argument("--profile", choices=PROFILES, default="default",
                   help="the profile the run is reported with (default: default)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.set_defaults(func=cmd_import)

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

    s = sub.add_parser(
        "validate", help="run the verification checks and the validation plan, then compare and build the report",
        description="Runs every solver of the plan over the verification checks (known answers) and the "
                    "validation cases, then compares and reports; it always ends with a report. It prints the "
                    "plan and its expected wall time first. Exit status: 0 = every run completed and nothing "
                    "regressed against the baseline of this profile; 1 = a run failed, a tracked metric "
                    "regressed, or a verification check that passed at the baseline fails now; 2 = bad input; "
                    "130 = interrupted (the report covers what finished).")
    s.add_argument("--cases", nargs="+", help="cases to validate (default: every built-in case)")
    s.add_argument("--solvers", nargs="+", help="solvers to run (default: the whole plan)")
    s.add_argument("--profile", choices=PROFILES, default="default",
                   help="settings profile: default, or quick (coarse, for a first look and for CI)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--report", help="report folder (default: reports/latest)")
    s.add_argument("--force", action="store_true", help="re-run even where complete runs exist")
    s.add_argument("--no-verification", action="store_true", help="skip the verification checks")
    s.add_argument("--update-baseline", action="store_true",
                   help="accept this report's figures and verification verdicts as the baseline of the profile")
    s.add_argument("--dry-run", action="store_true", help="only print the plan and its expected wall time")
    s.add_argument("--jobs", default=None, metavar="N",
                   help="run the plan on a local Dask cluster of N worker processes; auto: one per idle core "
                        "(one run after another in this process where only one core is idle or one run is to be "
                        "made); default $WORKBENCH_JOBS, else 1: one run after another in this process")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the plan on an existing Dask cluster: tcp://HOST:PORT of its `dask scheduler` (or a "
                        "scheduler file); the run root must be on storage every worker sees (docs/cluster.md)")
    s.add_argument("--convergence", action="store_true",
                   help="also the grid-convergence study of the level set on every case with an experiment "
                        "(spheric10): the plan's grid and two coarser ones (ratio 1.5), for the report's GCI "
                        "and validation uncertainty")
    s.add_argument("--ensemble", default="1", metavar="N",
                   help="also N - 1 perturbed members of every case with an experiment, for every solver of the "
                        "plan that defines a perturbation (member 0 is the plan's own run): the solvers' own "
                        "scatter beside the experiment's (default 1: none)")
    s.set_defaults(func=cmd_validate)

    s = sub.add_parser("report", help="compare the newest complete runs with experiment and build HTML + PDF")
    s.add_argument("--cases", nargs="+", help="cases to report (default: every built-in case)")
    s.add_argument("--profile", choices=PROFILES, default="default",
                   help="report the runs of this settings profile (default: default)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--out", default=str(Path("reports") / "latest"), help="report folder (default: reports/latest)")
    s.add_argument("--update-baseline", action="store_true",
                   help="accept the current figures as reports/baselines/<profile>/<case>.json")
    s.add_argument("--no-history", action="store_true", help="do not record the figures in reports/history")
    s.add_argument("--strict", action="store_true", help="exit 1 when a metric regressed against its baseline")
    s.set_defaults(func=cmd_report)

    s = sub.add_parser(
        "convergence", help="grid convergence study of one solver on one case: order, extrapolate, GCI",
        description="Runs (or reuses) the solver at three resolutions (refinement ratio >= 1.3 between "
                    "neighbours) and computes, for every impact's peak, impulse and time at every probe (the "
                    "free-sloshing period of a case without impacts), the observed order, the Richardson "
                    "extrapolate and the grid convergence index of Celik et al. (2008); oscillatory and "
                    "divergent outputs are named as such. Writes convergence.json and convergence.png under "
                    "<runs>/convergence/<case>/; the report shows every study of its cases.")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.add_argument("--solver", required=True, help="solver name")
    s.add_argument("--resolutions", nargs=3, type=float, required=True, metavar=("R1", "R2", "R3"),
                   help="three particle spacings / cell sizes in m")
    s.add_argument("--profile", choices=PROFILES, default="default", help="settings profile of the runs")
    s.add_argument("--end-time", type=float, help="simulated time in s (default: the case's run.end_time)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one solver setting (repeatable)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--force", action="store_true", help="run again even where complete runs exist")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=cmd_convergence)

    s = sub.add_parser(
        "ensemble", help="N members of one case and solver: the solver's own run-to-run scatter per impact",
        description="Runs (or reuses) members 0..N-1 of the case: member 0 is the ordinary run, member k the same "
                    "run with a physically negligible perturbation from seed k (stated in its meta.json: "
                    "particle positions by at most 0.5 % of the spacing, or the free surface by at most 5e-4 of "
                    "the water's height). Each member is a run of its own key, reused when asked again. Then "
                    "prints per impact the members' peaks and spread, and, where the experiment has a register "
                    "of repeated experiments, their percentiles in it and a Mann-Whitney comparison. The report "
                    "shows the ensemble beside the register.")
    s.add_argument("case", help="built-in case name or path of a .toml case file")
    s.add_argument("--solver", required=True, help="solver name (one that defines a perturbation)")
    s.add_argument("--members", type=int, required=True, metavar="N", help="number of members, member 0 included")
    s.add_argument("--profile", choices=PROFILES, default="default", help="settings profile of the runs")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one solver setting (repeatable)")
    s.add_argument("--runs", help="run root (default: $WORKBENCH_RUNS or ./runs)")
    s.add_argument("--force", action="store_true", help="run again even where complete runs exist")
    s.add_argument("--jobs", default=None, metavar="N",
                   help="members as tasks of a local Dask cluster of N workers; auto: one per idle core; "
                        "default $WORKBENCH_JOBS, else 1: one after another in this process")
    s.add_argument("--scheduler", metavar="ADDRESS", help="members as tasks of an existing Dask cluster")
    s.set_defaults(func=cmd_ensemble)

    s = sub.add_parser(
        "digitise", help="extract a curve from a plot image into an experiment CSV + source.toml stub + overlay PNG",
        description="Pixel coordinates are (column, row) of pixel centres, origin top-left, as image editors "
                    "show them. Calibrate each axis with two ticks: --x-cal COLUMN VALUE twice, --y-cal ROW "
                    "VALUE twice. Then extract by --colour or give --points. See docs/experiment.md.")
    s.add_argument("image", help="the plot image (PNG, JPEG, ...)")
    s.add_argument("--x-cal", nargs=2, type=float, action="append", metavar=("COLUMN", "VALUE"),
                   help="a time-axis reference: pixel column and its value (give it twice)")
    s.add_argument("--y-cal", nargs=2, type=float, action="append", metavar=("ROW", "VALUE"),
                   help="a value-axis reference: pixel row and its value (give it twice)")
    s.add_argument("--x-log", action="store_true", help="the time axis is logarithmic")
    s.add_argument("--y-log", action="store_true", help="the value axis is logarithmic")
    s.add_argument("--colour", "--color", help="curve colour: '#1f77b4', 'r,g,b' or a name (red, tab:blue)")
    s.add_argument("--tolerance", type=float, default=60.0, help="max RGB distance to the colour (0-441, default 60)")
    s.add_argument("--pick", choices=("median", "centre", "ridge", "upper", "lower"), default="median",
                   help="row per column: median of the matching pixels (default), centre of the stroke; for thick "
                        "lines ridge (the stroke's centreline) or the upper/lower edge moved in by half the width")
    s.add_argument("--line-width", type=float, help="line width in px for --pick upper/lower (default: measured)")
    s.add_argument("--region", nargs=4, type=float, metavar=("X0", "Y0", "X1", "Y1"),
                   help="search only this pixel box (e.g. the plot area)")
    s.add_argument("--exclude", nargs=4, type=float, action="append", metavar=("X0", "Y0", "X1", "Y1"),
                   help="ignore this pixel box, e.g. the legend (repeatable)")
    s.add_argument("--link", type=int, default=3, help="join pieces closer than this many px (dashes; default 3)")
    s.add_argument("--min-span", type=float, default=0.1,
                   help="drop pieces spanning fewer columns than this fraction of the longest (default 0.1)")
    s.add_argument("--no-extrema-correction", action="store_true",
                   help="do not move peaks/troughs to the stroke edge -+ half the line width")
    s.add_argument("--keep-occluded", action="store_true",
                   help="keep columns where another curve or text touches the stroke (left out by default)")
    s.add_argument("--points", help="manual pixel points instead of a colour: 'X,Y X,Y ...'")
    s.add_argument("--points-file", help="manual pixel points, one X,Y per line")
    s.add_argument("--probe", help="the case probe the curve measures (CSV column name), e.g. P1")
    s.add_argument("--name", help="curve name / file stem (default: the image name)")
    s.add_argument("--out", help="output folder (default: ./<image>-digitised)")
    s.add_argument("--t-unit", default="s", help="unit of the time axis: s | ms (default s)")
    s.add_argument("--p-unit", default="Pa", help="unit of the value axis: Pa | hPa | kPa | MPa | mbar | bar | psi | mmH2O")
    s.add_argument("--time-offset", type=float, default=0.0,
                   help="s added to t to put it on the simulation's time origin (written to source.toml)")
    s.add_argument("--force", action="store_true", help="overwrite an existing curve CSV of this name")
    s.add_argument("--list-colours", action="store_true", help="only list the image's most frequent colours")
    s.set_defaults(func=cmd_digitise)

    s = sub.add_parser("experiment", help="experiment sources: check a folder, (re)detect its impact peaks")
    esub = s.add_subparsers(dest="experiment_command", metavar="SUBCOMMAND")
    esub.required = True
    e = esub.add_parser("check", help="load and validate a source folder; re-detect its peaks and compare")
    e.add_argument("folder", help="folder holding source.toml")
    e.set_defaults(func=cmd_experiment_check)
    e = esub.add_parser("peaks", help="detect the impact peaks declared in [peaks] (print; --write stores them)")
    e.add_argument("folder", help="folder holding source.toml")
    e.add_argument("--write", action="store_true", help="write the peaks file named in [peaks]")
    e.set_defaults(func=cmd_experiment_peaks)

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
        from workbench.model.paths import set_data_dirs

        set_data_dirs(args.data_dir)
        if args.solver_dir:
            from workbench.solvers.registry import use_solver_files

            use_solver_files(args.solver_dir)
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
