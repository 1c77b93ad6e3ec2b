"""A run's impact peaks as its own largest pressures, its ensemble members, and their scores against
an impact register (step 8 of :mod:`workbench.compare.case_compare`).

**Like with like.** A register's values are maxima of 20 kHz records. A solver's peak is therefore
its own largest pressure in the impact: the largest value of ``probe_maxima.csv`` (each probe's
maximum over every probe interval, every time step counted: :class:`workbench.rundir.directory.ProbeSampler`)
within the impact's matching window t_i +- W, not the largest of the 1 ms probe samples. A run
without that file (one written before the workbench recorded it, or an imported one) falls back to
its samples, and the row says so.

**Members.** The members of a run are the complete runs of the same case content, solver, profile
and settings but for ``ensemble_member`` / ``ensemble_seed`` (:mod:`workbench.solvers.perturbation`);
member 0 is the run itself when it is the ordinary, unperturbed one. Each member's impacts are
matched against the same reference impacts as the run's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from workbench.rundir.directory import RunRecord, find_runs
from workbench.solvers.base import MEMBER, SEED

from .impacts import _like_reference, _match_impacts, _run_signals
from .register_scores import compare_samples, ensemble_spread, percentile_in, register_statistics, score_peak

PEAK_FROM_MAXIMA = "interval maxima"
PEAK_FROM_SAMPLES = "probe samples (no probe_maxima.csv)"


def member_index(rec: RunRecord) -> int:
    return int((rec.meta.get("settings") or {}).get(MEMBER, 0))


def _without_member(settings: dict | None) -> str:
    return json.dumps({k: v for k, v in (settings or {}).items() if k not in (MEMBER, SEED)}, sort_keys=True)


def find_members(rec: RunRecord, runs_root: Path | None = None,
                 candidates: list[RunRecord] | None = None) -> list[RunRecord]:
    """The complete runs that are ensemble members of ``rec`` (``rec`` itself included), by member index
    (the newest run of each index), among ``candidates`` (complete runs, newest first) or the run root's."""
    meta = rec.meta
    case_hash = meta.get("case", {}).get("content_hash")
    profile = meta.get("profile", "default")
    mine = _without_member(meta.get("settings"))
    found: dict[int, RunRecord] = {}
    if candidates is None:
        candidates = find_runs(runs_root if runs_root is not None else rec.path.parent.parent, case=rec.case_name)
    for other in candidates:
        m = other.meta
        if (other.solver != rec.solver or m.get("case", {}).get("content_hash") != case_hash or m.get("profile", "default") != profile
                or m.get("solver_version") != meta.get("solver_version")
                or _without_member(m.get("settings")) != mine):
            continue
        found.setdefault(member_index(other), other)  # find_runs: newest first
    found.setdefault(member_index(rec), rec)
    return [found[k] for k in sorted(found)]


def run_peak(rec: RunRecord, probe: str, t_lo: float, t_hi: float,
             maxima: pd.DataFrame | None = None) -> tuple[float, float, str]:
    """(largest pressure, its time, what it was read from) of ``probe`` in [t_lo, t_hi]: the interval
    maxima whose interval (t_{k-1}, t_k] meets the window, else the samples."""
    table = maxima if maxima is not None else rec.probe_maxima()
    source = PEAK_FROM_MAXIMA
    if table is None or probe not in table:
        table, source = rec.probes(), PEAK_FROM_SAMPLES
    t = table["t"].to_numpy(dtype=float)
    p = table[probe].to_numpy(dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    sel = (t >= t_lo) & (t <= t_hi + (dt if source == PEAK_FROM_MAXIMA else 0.0)) & np.isfinite(p)
    if not sel.any():
        return float("nan"), float("nan"), source
    i = np.flatnonzero(sel)[int(np.argmax(p[sel]))]
    return float(p[i]), float(t[i]), source


def impact_peaks(rec: RunRecord, probe: str, matched: pd.DataFrame, half_window: float) -> list[dict[str, Any]]:
    """Per reference impact: the run's own largest pressure in the matching window (NaN where the
    impact was missed), with the sampled peak beside it."""
    maxima = rec.probe_maxima()
    out = []
    for r in matched.itertuples():
        row = {"impact": int(r.impact), "sampled_peak": float(r.p), "impulse": float(r.impulse),
               "peak": float("nan"), "t_peak": float("nan"), "peak_from": ""}
        if np.isfinite(r.p):
            row["peak"], row["t_peak"], row["peak_from"] = run_peak(rec, probe, r.t_ref - half_window,
                                                                     r.t_ref + half_window, maxima)
        out.append(row)
    return out


def member_impacts(members: list[RunRecord], probe: str, pc, run: RunRecord,
                   run_impacts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every member's impacts of ``probe`` matched against the comparison's reference impacts (the
    compared run's own, ``run_impacts``, are taken as they are, not matched again)."""
    out = []
    others = {str(i): rec for i, rec in enumerate(members) if rec.path != run.path}
    signals = _run_signals(others, probe)
    for i, rec in enumerate(members):
        if rec.path == run.path:
            impacts = run_impacts
        elif str(i) in signals:
            matched = _match_impacts(pc.reference_impacts, _like_reference(signals[str(i)], pc.reference),
                                     pc.half_window, pc.reference, pc.reference_measures, pc.level_window)
            impacts = impact_peaks(rec, probe, matched, pc.half_window)
        else:
            continue
        out.append({"member": member_index(rec), "seed": (rec.meta.get("settings") or {}).get(SEED),
                    "run_dir": str(rec.path), "impacts": impacts})
    return out


def register_rows(pc, solver: str, own: list[dict[str, Any]], members: list[dict[str, Any]],
                  register) -> list[dict[str, Any]]:
    """Per impact of the register: the run's peak and its scores, the members' spread and the
    two-sample comparison (with fewer than 2 members: none)."""
    rows = []
    for k in register.impacts:
        values = register.values_of(k)
        mine = next((r for r in own if r["impact"] == k), None)
        row: dict[str, Any] = {"probe": pc.probe, "solver": solver, "impact": k, "register": register.name}
        if mine is not None and np.isfinite(mine["peak"]):
            row.update(score_peak(values, mine["peak"]))
            row.update(sampled_peak=mine["sampled_peak"], t_peak=mine["t_peak"], peak_from=mine["peak_from"])
        else:
            row.update(peak=None, percentile=None, inside_band=None, iqr_distance=None,
                       register=register_statistics(values),
                       note="no matched impact" if mine is not None else "the reference has no such impact")
        peaks = _member_values(members, k, "peak")
        if len(members) > 1:
            row["members"] = {"n_runs": len(members), "peaks": [None if not np.isfinite(v) else v for v in peaks],
                              "spread": ensemble_spread(np.array(peaks)),
                              "versus_register": compare_samples(np.array(peaks), values),
                              "percentiles": [None if not np.isfinite(v) else percentile_in(values, v)
                                              for v in peaks]}
        rows.append(row)
    return rows


def _member_values(members: list[dict[str, Any]], impact: int, key: str) -> list[float]:
    out = []
    for m in members:
        r = next((x for x in m["impacts"] if x["impact"] == impact), None)
        out.append(float(r[key]) if r is not None and r[key] is not None else float("nan"))
    return out


def run_to_run_uncertainty(members: list[dict[str, Any]], impact: int, quantity: str) -> tuple[float | None, int]:
    """(sample standard deviation of the members' ``quantity`` ("peak" on the reference's resolution,
    i.e. the sampled peak the V&V rows use, or "impulse") at ``impact``, members counted); None below 2."""
    key = "sampled_peak" if quantity == "peak" else quantity
    v = np.array(_member_values(members, impact, key))
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return None, int(len(v))
    return float(np.std(v, ddof=1)), int(len(v))
