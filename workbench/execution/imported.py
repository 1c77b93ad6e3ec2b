"""Results computed elsewhere (a cluster, a commercial code) turned into a run directory.

``workbench import CASE --solver NAME --probes FILE [--surfaces DIR] [--note TEXT]`` checks the
probes file against the case (its columns against the case's probes, its numbers, its time range
against the case's: every problem one line, exit status 2, nothing written), resamples it onto the
case's sample times (linearly, as for any outside program) and writes a complete run directory
``<runs>/<case>/<NAME>-<key>/`` whose key hashes the case, the solver name and the file's sha256
(the same file imported twice is the same run). ``meta.json`` records the provenance under
``imported``: the file's path and sha256, the import time, the note, and the surface files copied
(each with its sha256). The original file is kept as ``imported/probes.csv``. The run is compared,
reported and tracked like any run; the report's runs table marks it "imported".
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import platform
import shutil
from pathlib import Path
from typing import Any

from workbench import __version__
from workbench.errors import InputError, WorkbenchError
from workbench.files import canonical_json, sha256_of
from workbench.model.case import Case
from workbench.model.toml_tables import NAME_RULE, is_name
from workbench.rundir.directory import RunDirectory, RunRecord, default_runs_root, git_commit, is_complete

from workbench.solvers.outside.contract import OutputProblem, check_probes, check_surfaces

IMPORTED_FOLDER = "imported"


class ImportProblems(WorkbenchError):
    """Every problem of an import, one per line (the CLI prints each on its own line)."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


def import_run(case: Case, solver: str, probes_file: Path, surfaces: Path | None = None, note: str = "",
               runs_root: Path | None = None, profile: str = "default") -> tuple[RunRecord, bool]:
    """(the run, whether a run of the same file existed already). Raises InputError / ImportProblems
    before anything is written."""
    from workbench.solvers.base import PROFILES

    if not is_name(solver):
        raise InputError(None, "--solver", f"{solver!r} is not a usable solver name", NAME_RULE)
    from workbench.solvers.registry import solver_names

    if solver in solver_names():  # an import must not pass for (or hide) the runs of a solver of the table
        raise InputError(None, "--solver", f"{solver} is a solver of the workbench; imported results need a name "
                         "of their own", f"another name, e.g. {solver}-imported")
    if profile not in PROFILES:
        raise InputError(None, "--profile", f"unknown profile {profile!r}", " | ".join(PROFILES))
    probes_file = Path(probes_file)
    t, values, problems = check_probes(probes_file, case, str(probes_file))
    surface_files: list[Path] = []
    if surfaces is not None:
        surfaces = Path(surfaces)
        if not surfaces.is_dir():
            problems.append(f"{surfaces}: --surfaces is not a folder")
        else:
            try:
                surface_files = check_surfaces(surfaces, str(surfaces))
            except OutputProblem as err:
                problems.append(str(err))
            if not surface_files and not problems:
                problems.append(f"{surfaces}: no surface_t*.csv files (columns t, polyline, x, y)")
    if problems:
        raise ImportProblems(problems)
    digest = sha256_of(probes_file)
    key = hashlib.sha256(canonical_json({"case": case.fingerprint(), "solver": solver, "imported": digest,
                                         "profile": profile}).encode()).hexdigest()[:12]
    root = Path(runs_root) if runs_root is not None else default_runs_root()
    final = root / case.name / f"{solver}-{key}"
    if is_complete(final):
        return RunRecord(final), True
    staging = final.with_name(f".{final.name}.partial")
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    try:
        run_dir = RunDirectory(staging, case)
        run_dir.sampler.push_series(t, values)
        (staging / IMPORTED_FOLDER).mkdir()
        shutil.copy2(probes_file, staging / IMPORTED_FOLDER / "probes.csv")
        copied = []
        for f in surface_files + (sorted(surfaces.glob("surface_t*.vtu")) if surfaces is not None else []):
            shutil.copy2(f, run_dir.snapshot_dir / f.name)
            copied.append({"file": f.name, "sha256": sha256_of(f)})
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        from .runner import _case_meta

        meta: dict[str, Any] = {
            "status": "complete", "case": _case_meta(case), "solver": solver, "variant": "imported",
            "solver_version": None, "settings": {}, "profile": profile, "run_key": key, "resolution": None,
            "elements": None, "element_name": None, "steps": None, "counts": {}, "details": {},
            "imported": {"probes_file": str(probes_file.resolve()), "sha256": digest, "imported_at": now,
                         "note": note, "rows": int(len(t)), "t_range": [float(t[0]), float(t[-1])],
                         "surfaces_folder": str(surfaces.resolve()) if surfaces is not None else None,
                         "surfaces": copied},
            "package_version": __version__, "git_commit": git_commit(), "host": platform.node(),
            "started": now, "finished": now, "wall_time_s": None, "error": None,
            "samples_written": run_dir.sampler.filled,
        }
        run_dir.write_probes()
        run_dir.write_meta(meta)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if final.exists():  # a failed or partial directory of the same key: replaced
        shutil.rmtree(final)
    staging.rename(final)
    return RunRecord(final), False
