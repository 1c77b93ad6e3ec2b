"""`workbench bench SOLVER`: speed figures of a solver on a case (default case1, 1 s simulated).

Each measured run is a fresh `workbench run` subprocess in a temporary run root, so its peak memory
is its own. A short warm-up run first fills numba's on-disk cache, so the figures are for cached
code (the compile time is printed separately).

Each figure also carries the run's CPU seconds (the child process's own accounting), its thread
count and the machine's load average before and after it: on a shared machine the wall time of a
run with two threads doubles when another job holds a core (the level set's first second of case1:
4.5 s on one thread, ~2 s on two on a quiet machine, docs/mps.md "The level-set bench"), and only
these figures tell a slower code from a busier machine. Each figure is appended as one row to the
bench history: ``$WORKBENCH_BENCH_HISTORY`` if set, else ``history/bench.csv`` of the records' folder
(``reports/history/bench.csv`` of the checkout, or ``$WORKBENCH_RECORDS``), so that the next
regression shows against the same columns.

``wall_s`` is the run's own wall time (meta.json ``wall_time_s``). A solver's once-per-process
start-up (the level set's numba kernels loaded from the cache, ~1 s of CPU) is outside it and has a
column of its own, ``startup_s`` (meta.json ``startup_s``); ``run_cpu_s`` is the CPU time of the same
span as ``wall_s`` (meta.json ``cpu_time_s``: all threads, and child processes such as interFoam),
``cpu_s`` the whole child process (start-up and imports included).
"""

from __future__ import annotations

import csv
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from workbench.model.case import load_case
from workbench.errors import WorkbenchError
from workbench.rundir.directory import RunRecord, format_counts, git_commit
from workbench.solvers.registry import get_solver

SIMULATED_TARGET_S = 10.0
HISTORY_ENV = "WORKBENCH_BENCH_HISTORY"
HISTORY_COLUMNS = ("date", "commit", "solver", "variant", "case", "simulated_s", "resolution", "steps", "wall_s",
                   "cpu_s", "threads", "load_before", "load_after", "startup_s", "run_cpu_s")


def history_path() -> Path:
    """Where bench figures are appended: $WORKBENCH_BENCH_HISTORY, else the records' history/bench.csv."""
    from workbench.files import records_dir

    env = os.environ.get(HISTORY_ENV)
    return Path(env) if env else records_dir() / "history" / "bench.csv"


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _append_history(path: Path, fig: dict) -> None:
    commit = git_commit()  # before the history (itself tracked in a checkout) is touched
    new = not path.is_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    if not new:  # a history written with fewer columns: rewritten once with today's (old rows blank there)
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
            header = tuple(rows[0].keys()) if rows else None
        if header is not None and header != HISTORY_COLUMNS:
            with path.open("w", newline="") as f:
                writer = csv.DictWriter(f, HISTORY_COLUMNS, extrasaction="ignore", restval="")
                writer.writeheader()
                writer.writerows(rows)
    with path.open("a", newline="") as f:
        writer = csv.writer(f)
        if new:
            writer.writerow(HISTORY_COLUMNS)
        writer.writerow([fig.get(c, "") if c not in ("date", "commit") else
                         (datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M") if c == "date" else commit)
                         for c in HISTORY_COLUMNS])


def _run(case: str, solver: str, end_time: float, resolution: float | None, overrides: dict, root: Path) -> RunRecord:
    cmd = [sys.executable, "-m", "workbench", "run", case, "--solver", solver, "--end-time", str(end_time),
           "--runs", str(root), "--force", "--quiet"]
    if resolution is not None:
        cmd += ["--resolution", str(resolution)]
    for k, v in overrides.items():
        cmd += ["--set", f"{k}={json.dumps(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else v}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise WorkbenchError(f"bench run failed: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
    return RunRecord(Path(r.stdout.strip().splitlines()[-1]))


def bench(solver_name: str, case_name: str = "case1", end_time: float = 1.0, resolution: float | None = None,
          overrides: dict | None = None, json_out: Path | None = None) -> int:
    solver = get_solver(solver_name)
    case = load_case(case_name)
    overrides = dict(overrides or {})
    figures = []
    with tempfile.TemporaryDirectory(prefix="workbench-bench-") as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        _run(case_name, solver_name, min(end_time, max(case.run.probe_interval * 20, 0.02)), resolution, overrides, root)
        warmup = time.perf_counter() - t0
        print(f"bench {solver_name} on {case_name}: warm-up (compile + cache) {warmup:.1f} s", file=sys.stderr)
        for label, extra in solver.bench_settings(case):
            load_before = os.getloadavg()[0]
            cpu0 = _children_cpu()
            rec = _run(case_name, solver_name, end_time, resolution, {**overrides, **extra}, root)
            cpu = _children_cpu() - cpu0  # the whole child process (start-up included)
            m = rec.meta
            wall = float(m["wall_time_s"])
            steps = int(m.get("steps") or 0)
            counts = m.get("counts") or {}
            n = int(counts.get("particles") or counts.get("cells") or counts.get("fluid_particles") or 0)
            fig = {
                "solver": solver_name, "variant": label, "case": case_name, "simulated_s": end_time,
                "resolution": m.get("resolution"), "counts": counts, "steps": steps, "wall_s": wall,
                "steps_per_s": steps / wall if wall else None,
                "element_steps_per_s": n * steps / wall if wall and n else None,
                f"projected_wall_for_{SIMULATED_TARGET_S:g}s": wall * SIMULATED_TARGET_S / end_time,
                "peak_rss_mb": m.get("peak_rss_mb"), "threads": m.get("threads"), "details": m.get("details", {}),
                "cpu_s": round(cpu, 2), "load_before": round(load_before, 2), "load_after": round(os.getloadavg()[0], 2),
                "startup_s": m.get("startup_s"), "run_cpu_s": m.get("cpu_time_s"),
            }
            figures.append(fig)
            proj = fig[f"projected_wall_for_{SIMULATED_TARGET_S:g}s"]
            print(f"{solver_name}[{label}] {case_name} res={fig['resolution']} ({format_counts(counts)}) steps={steps} "
                  f"wall={wall:.2f}s steps/s={fig['steps_per_s'] or 0:.1f} "
                  f"elem-steps/s={(fig['element_steps_per_s'] or 0):.3g} "
                  f"projected {SIMULATED_TARGET_S:g}s: {proj:.1f}s peak RSS={fig['peak_rss_mb']} MB"
                  + (f" threads={fig['threads']}" if fig["threads"] else "")
                  + (f" start-up={fig['startup_s']:.2f}s (not in wall)" if fig["startup_s"] else "")
                  + (f" run cpu={fig['run_cpu_s']:.2f}s" if fig["run_cpu_s"] is not None else "")
                  + f" process cpu={fig['cpu_s']:.1f}s load={fig['load_before']:.2f}->{fig['load_after']:.2f}")
            _append_history(history_path(), fig)
            timers = (fig["details"] or {}).get("timers_s") or {}
            if timers:  # where the time goes (the in-house solvers' stage timers)
                total = sum(timers.values()) or 1.0
                print("  stages: " + ", ".join(f"{k} {100 * v / total:.0f} %" for k, v in
                                              sorted(timers.items(), key=lambda kv: -kv[1])))
    print(f"bench figures appended to {history_path()}", file=sys.stderr)
    if end_time < case.run.end_time:
        print(f"note: the projection scales the first {end_time:g} s; sloshing gets more violent later and the "
              f"time step shrinks, so it is a lower bound (measure the whole case with --end-time "
              f"{case.run.end_time:g})", file=sys.stderr)
    full = _full_runs(case, solver_name)
    for line in full:
        print(line)
    if json_out:
        json_out.write_text(json.dumps({"warmup_s": warmup, "figures": figures, "full_runs": full}, indent=2))
    return 0


def _full_runs(case, solver_name: str) -> list[str]:
    """What complete runs of the whole case in the default run root took (measured, never projected)."""
    from workbench.rundir.directory import find_runs

    lines = []
    for rec in find_runs(None, case=case.name, solver=solver_name):
        m = rec.meta
        simulated = float((m.get("case") or {}).get("end_time") or 0)
        if not rec.complete or simulated < case.run.end_time:
            continue
        wall, steps = float(m.get("wall_time_s") or 0), int(m.get("steps") or 0)
        lines.append(f"full run {rec.path}: {simulated:g} s simulated in {wall:.0f} s wall, {steps} steps "
                     f"({steps / wall if wall else 0:.1f} steps/s), resolution {m.get('resolution')}, "
                     f"commit {m.get('git_commit', '?')}"
                     + (f", {m['threads']} threads" if m.get("threads") else ""))
    return lines
