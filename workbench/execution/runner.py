"""Run one case with one solver into its run directory (or reuse the complete run with the same key).

Layout: ``<runs root>/<case name>/<solver>-<key>/``. The run is built in a hidden staging folder
``.<solver>-<key>.partial`` beside it and moved into place when it ends:

- complete: it replaces any earlier run of that key;
- failed or interrupted: it becomes the run directory, unless a complete run of the same key
  already exists (a ``--force`` re-run), in which case it is kept as ``<solver>-<key>.failed`` and
  the complete run stays untouched.

Several processes may share a run root (``validate --jobs``, Dask workers, two commands at once):
the run is built under its lock ``.<solver>-<key>.lock`` (:mod:`.locks`). A process that finds the
lock held waits for it, then reuses the run the owner completed; a lock whose owner is dead (a
worker killed mid-run) is taken over and the owner's staging folder discarded. A staging folder is
hidden (its name starts with a dot), so no reader ever takes it for a run.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import resource
import shutil
import time
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from workbench import __version__
from workbench.model.case import Case
from workbench.errors import RunFailed, SolverFailure
from .locks import LockOwner, RunLock, lock_path
from .progress import NullProgress, Progress
from workbench.rundir.directory import (META, RunDirectory, RunRecord, default_runs_root, git_commit, is_complete, run_key)
from workbench.solvers.base import Solver, ensemble_member
from workbench.solvers.registry import get_solver
from workbench.solvers.threads import ThreadGovernor, is_auto, thread_count, threads_held_longest, use_threads


@dataclass
class RunOutcome:
    record: RunRecord
    reused: bool

    @property
    def path(self) -> Path:
        return self.record.path


def run_directory_for(case: Case, solver: Solver, settings: dict, runs_root: Path | None = None) -> Path:
    root = Path(runs_root) if runs_root is not None else default_runs_root()
    key = run_key(case, solver.name, solver.version, settings)
    return root / case.name / f"{solver.name}-{key}"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _case_meta(case: Case) -> dict[str, Any]:
    return {
        "name": case.name,
        "file": str(case.path) if case.path else None,
        "content_hash": case.content_hash(),
        "description": case.description,
        "end_time": case.run.end_time,
        "probe_interval": case.run.probe_interval,
        "probes": [{"name": p.name, "x": p.x, "y": p.y, "wall": p.wall, "assumed": p.assumed, "note": p.note}
                   for p in case.probes],
        "fingerprint": case.fingerprint(),
    }


def _finished_stamp(path: Path) -> str | None:
    """When the complete run at ``path`` finished (None: there is none)."""
    return RunRecord(path).meta.get("finished") if is_complete(path) else None


def _cpu_seconds() -> float:
    """CPU seconds of this process (all its threads) and of its finished children (interFoam, ...):
    beside ``wall_time_s`` it tells a slower code from a busier machine."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_case(case: Case, solver_name: str, overrides: dict[str, Any] | None = None, *,
             profile: str = "default", runs_root: Path | None = None, force: bool = False,
             show_progress: bool = True, observer: Callable[[Progress], None] | None = None,
             on_wait: Callable[[LockOwner | None], None] | None = None) -> RunOutcome:
    """Run (or reuse) ``case`` with the named solver; returns the run record and whether it was reused.

    Raises :class:`WorkbenchError` (after writing the failed run's directory) when the run fails.
    ``observer`` is called with the run's progress at every update (the Dask executor reports it to
    its client). When another process is building the same run, this waits for it (``on_wait`` is
    called once with the lock's owner) and reuses it (also with ``force``: a run completed while we
    waited is a fresh one).
    """
    solver = get_solver(solver_name)
    solver.check_case(case)
    settings = solver.resolve_settings(case, overrides, profile)
    # meta.json's "overrides": what the overrides changed from the profile's defaults, typed as the
    # settings hold them (the key follows the settings, so an override equal to its default is the
    # profile's own run and is recorded as none)
    defaults = solver.default_settings(case, profile)
    asked = {key: settings[key] for key in (overrides or {})
             if key in settings and (key not in defaults or settings[key] != defaults[key])}
    final = run_directory_for(case, solver, settings, runs_root)
    if not force and is_complete(final):
        return RunOutcome(RunRecord(final), reused=True)
    before = _finished_stamp(final)
    label = f"{case.name}/{solver.name}"

    def waiting(owner: LockOwner | None) -> None:
        if on_wait is not None:
            on_wait(owner)
        if show_progress:
            who = owner.describe() if owner is not None else "an unknown owner"
            print(f"{label}: waiting for the run that {who} is building ({final})", file=sys.stderr, flush=True)

    with RunLock(lock_path(final), label=label, on_wait=waiting) as lock:
        # completed by another process since our first look (while we waited, or just before)
        if is_complete(final) and (not force or _finished_stamp(final) != before):
            return RunOutcome(RunRecord(final), reused=True)
        return _build(case, solver, settings, asked, final, profile, show_progress, observer, lock)


#: the packages whose versions can change a run's last bits (and a particle method's chaotic rest)
NUMERICAL_PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "pyamg")


def _numerical_packages() -> dict[str, str | None]:
    """The installed versions of :data:`NUMERICAL_PACKAGES` (None: not installed), for meta.json: the
    same code gave the MPS verification checks other values on another machine (docs/mps.md, "Speed,
    issue 25, fourth part"), and these say what differed."""
    from importlib.metadata import PackageNotFoundError, version

    found: dict[str, str | None] = {}
    for name in NUMERICAL_PACKAGES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = None
    return found


def _build(case: Case, solver: Solver, settings: dict, asked: dict, final: Path, profile: str, show_progress: bool,
           observer: Callable[[Progress], None] | None, lock: RunLock) -> RunOutcome:
    """Build the run in its staging folder (the caller holds the run's lock) and move it into place."""
    threads = thread_count() if solver.uses_threads else None  # before anything is written
    staging = final.with_name(f".{final.name}.partial")
    if staging.exists():
        # left by a process that died mid-run (we hold the lock: nobody else is writing it)
        shutil.rmtree(staging)
        if show_progress:
            why = (f"its owner {lock.taken_over.describe()} is no longer running" if lock.taken_over is not None
                   else "left by an interrupted run")
            print(f"{case.name}/{solver.name}: discarded the staging folder {staging} ({why})", file=sys.stderr,
                  flush=True)
    staging.mkdir(parents=True)
    run_dir = RunDirectory(staging, case)
    meta: dict[str, Any] = {
        "status": "running",
        "case": _case_meta(case),
        "solver": solver.name,
        "variant": solver.variant,
        "solver_version": solver.version,
        "overrides": asked,
        "settings": settings,
        "profile": profile,
        "run_key": final.name.split("-")[-1],
        "resolution_requested": settings.get("resolution"),
        "resolution": settings.get("resolution"),
        "elements": solver.element_count(case, settings),
        "element_name": solver.element_name,
        "package_version": __version__,
        "git_commit": git_commit(),
        "host": platform.node(),
        "python": platform.python_version(),
        "packages": _numerical_packages(),
        "pid": os.getpid(),
        "threads": threads,
        "started": _now(),
        "error": None,
    }
    member, seed = ensemble_member(settings)
    meta["ensemble"] = ({"member": member, "seed": seed, "perturbation": solver.perturbation(case, settings)}
                        if member else {"member": 0, "perturbation": "none: the ordinary, unperturbed run"})
    if lock.taken_over is not None:
        meta["took_over_lock_of"] = lock.taken_over.describe()
    run_dir.write_meta(meta)
    progress = (Progress(case.run.end_time, label=f"{case.name}/{solver.name}") if show_progress
                else NullProgress(case.run.end_time))
    if observer is not None:
        progress.hooks.append(lambda: observer(progress))
    t0 = time.perf_counter()
    cpu0 = _cpu_seconds()
    status, error, exc = "complete", None, None
    governor = None
    try:
        if threads is not None:
            use_threads(threads)
        # once per process: the solver's start-up (numba kernels loaded from the cache), off the run's
        # clock; inside the try, so that a start-up that fails is a failed run with its reason
        solver.prepare(case, settings)
        meta["startup_s"] = round(time.perf_counter() - t0, 3)
        t0, cpu0 = time.perf_counter(), _cpu_seconds()
        if threads is not None:
            governor = ThreadGovernor(threads, auto=is_auto())
            progress.hooks.append(governor.poll)
        result = solver.run(case, settings, run_dir, progress)
        if not run_dir.sampler.done:
            raise SolverFailure(f"solver ended with {run_dir.sampler.filled}/{len(run_dir.sampler.times)} "
                                "probe samples filled")
        meta.update(steps=result.steps, counts=result.counts, details=result.details)
        if result.resolution is not None:
            meta["resolution"] = result.resolution
    except SolverFailure as err:
        status, error, exc = "failed", str(err), err
        meta.update(failed_time=err.time, failed_step=err.step)
        if err.log_tail:
            meta["log_tail"] = err.log_tail
    except KeyboardInterrupt:
        status, error = "interrupted", "interrupted by the user"
        raise
    except Exception as err:  # a bug or an unexpected condition: keep the traceback in the run
        status, error, exc = "failed", f"{type(err).__name__}: {err}", err
        (staging / "error.log").write_text(traceback.format_exc(), encoding="utf-8")
    finally:
        progress.close()
        if governor is not None:
            meta["thread_changes"] = governor.changes  # (wall s, threads) from the start
            meta["thread_trials"] = governor.trials  # (wall s, ms a step under each count, choice)
            # the run's thread count: the one in force longest (the start's may have been a trial's)
            meta["threads"] = threads_held_longest(governor.changes, time.perf_counter() - t0)
            use_threads(governor.cores)  # the next run in this process starts from all cores
        meta.update(status=status, error=error, wall_time_s=round(time.perf_counter() - t0, 3),
                    cpu_time_s=round(_cpu_seconds() - cpu0, 3),
                    peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
                    samples_written=run_dir.sampler.filled, finished=_now())
        run_dir.write_probes()
        run_dir.write_meta(meta)
        target = _place(staging, final, status)
    if status != "complete":
        hint = f" (see {target / 'error.log'})" if (target / "error.log").exists() else ""
        raise RunFailed(f"run failed: {error}; run directory {target}{hint}", target) from exc
    return RunOutcome(RunRecord(target), reused=False)


def _place(staging: Path, final: Path, status: str) -> Path:
    if status == "complete" or not is_complete(final):
        if final.exists():
            shutil.rmtree(final)
        staging.rename(final)
        return final
    failed = final.with_name(final.name + ".failed")
    if failed.exists():
        shutil.rmtree(failed)
    staging.rename(failed)
    return failed


__all__ = ["run_case", "run_directory_for", "RunOutcome", "META"]
