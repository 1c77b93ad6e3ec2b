"""What runs cost on this machine: recorded wall times, and the expected wall time of a plan.

Every run that ``workbench validate`` completes appends a row (case, case content hash, solver,
profile, resolution, wall time, steps, threads, host, commit) to ``reports/history/run_costs.csv``,
which is committed with the metrics history. Before it starts, validate reads it back: a task's
expected wall time is the newest record of the same case content, solver, profile and resolution,
else the newest of the same case name, solver and profile (an earlier version of the case), else
unknown (said so, never guessed). A task whose complete run already exists costs nothing (reused).
"""

from __future__ import annotations

import datetime as _dt
import platform
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.files import atomic_write_csv, records_dir
from workbench.rundir.directory import RunRecord, format_resolution

from .locks import RunLock

COSTS_FILE = records_dir() / "history" / "run_costs.csv"
COLUMNS = ["recorded", "case", "case_hash", "solver", "profile", "resolution", "elements", "end_time", "wall_time_s",
           "steps", "threads", "host", "git_commit"]
#: a run never recorded is estimated from the nearest recorded run of the same solver as
#: cost ~ N^SCALING_EXPONENT x T: N elements (cells, particles), T simulated time; 1.5 because the
#: cost of a step grows with N and the number of steps with 1 / spacing ~ N^0.5 in 2-D (a rough
#: figure, said so in the plan)
SCALING_EXPONENT = 1.5



def load_costs(path: Path = COSTS_FILE) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        return pd.DataFrame(columns=COLUMNS)
    df = pd.read_csv(path, dtype={"resolution": str, "case_hash": str}, keep_default_na=False)
    for c in COLUMNS:
        if c not in df:
            df[c] = ""
    return df


def record_costs(records: list[RunRecord], path: Path = COSTS_FILE) -> None:
    """Append the wall time of each newly completed run."""
    rows = []
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    for rec in records:
        m = rec.meta
        if not rec.complete:
            continue
        rows.append({"recorded": now, "case": m["case"]["name"], "case_hash": m["case"]["content_hash"],
                     "solver": rec.solver, "profile": m.get("profile", "default"),
                     "resolution": format_resolution(rec.requested_resolution), "elements": m.get("elements") or "",
                     "end_time": (m.get("case") or {}).get("end_time") or "", "wall_time_s": m.get("wall_time_s"),
                     "steps": m.get("steps"), "threads": m.get("threads") or "", "host": m.get("host") or platform.node(),
                     "git_commit": m.get("git_commit") or ""})
    if not rows:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # two validate commands may end at once: read, append and write under a lock, or one's rows are lost
    with RunLock(path.with_name(f".{path.name}.lock"), label="run costs", poll=0.1):
        old = load_costs(path)
        new = pd.DataFrame(rows, columns=COLUMNS)
        out = pd.concat([old, new], ignore_index=True) if len(old) else new
        atomic_write_csv(path, out, float_format="%.6g")


def expected_wall_time(costs: pd.DataFrame, case_name: str, case_hash: str, solver: str, profile: str,
                       resolution, elements: int | None = None,
                       end_time: float | None = None,
                       kin: tuple[str, ...] = ()) -> tuple[float | None, str]:
    """(seconds, where the figure comes from) for one run, or (None, 'no recorded run').

    The newest record of the same case content, solver, profile and resolution; else of the same case
    name, solver and profile; else, given the run's ``elements`` and ``end_time``, the nearest recorded
    run of the same solver (in element count) scaled by (N / N_rec)^1.5 (T / T_rec), said to be an
    estimate; else the same from the nearest run of a ``kin`` solver (the same solver package, e.g. a
    new scheme of the MPS solver before its first run)."""
    if costs.empty:
        return None, "no recorded run"
    same = costs[(costs["solver"] == solver) & (costs["profile"] == profile)]
    exact = same[(same["case_hash"] == case_hash) & (same["resolution"] == format_resolution(resolution))]
    if len(exact):
        row = exact.iloc[-1]
        return float(row["wall_time_s"]), f"recorded {str(row['recorded'])[:10]} on {row['host']}"
    similar = same[same["case"] == case_name]
    if len(similar):
        row = similar.iloc[-1]
        return float(row["wall_time_s"]), (f"recorded {str(row['recorded'])[:10]} for an earlier version of the "
                                           f"case (resolution {row['resolution'] or '-'})")
    if elements and end_time:
        for names in ([solver], [k for k in kin if k != solver]):
            rows = costs[costs["solver"].isin(names)].copy()
            rows["n"] = pd.to_numeric(rows["elements"], errors="coerce")
            rows["t_end"] = pd.to_numeric(rows["end_time"], errors="coerce")
            rows["wall"] = pd.to_numeric(rows["wall_time_s"], errors="coerce")
            rows = rows[(rows["n"] > 0) & (rows["t_end"] > 0) & (rows["wall"] > 0)]
            if len(rows):
                row = rows.loc[(np.log(rows["n"]) - np.log(elements)).abs().idxmin()]
                factor = (elements / row["n"]) ** SCALING_EXPONENT * (end_time / row["t_end"])
                whose = "" if row["solver"] == solver else f"{row['solver']} on "
                return float(row["wall"] * factor), (f"estimated from {whose}{row['case']} ({int(row['n']):,} "
                                                     f"elements, {row['t_end']:g} s: {row['wall']:.0f} s) "
                                                     f"x (N/N')^1.5 (T/T')")
    return None, "no recorded run"


def expected_makespan(seconds: list[float | None], workers: int) -> float:
    """The plan's expected wall time on ``workers`` workers that take the longest run first (each
    run to the worker that is free first), from the runs' expected costs (unknown ones left out)."""
    free = [0.0] * max(int(workers), 1)
    for cost in sorted((s for s in seconds if s is not None), reverse=True):
        k = min(range(len(free)), key=free.__getitem__)
        free[k] += cost
    return max(free)
