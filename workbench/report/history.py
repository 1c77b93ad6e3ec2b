"""Metrics tracked across commits, and baselines that flag regressions, keyed by what makes figures comparable.

A figure (say case1 P4 mps mean |peak error|) only compares with another measured the same way: the
same settings profile, the same solver resolution and the same reference (the experiment, or a
reference solver at its resolution). So every tracked row carries ``profile``, ``resolution`` and
``reference``:

- ``reports/history/metrics.csv``: one row per (commit, profile, case, probe, solver, metric);
- ``reports/history/verification.csv``: every verification check's value per (commit, profile,
  solver, check), passing checks too;
  building a report appends the current figures, replacing rows of the same commit, profile and case.
  It is committed, so the report can show how each error metric moved over the project's history.
- ``reports/baselines/<profile>/<case>.json``: the accepted figures of a case for one profile, with a
  tolerance per metric (``workbench report --update-baseline`` writes them). A quick run is compared
  with the quick baseline or with none. A report lists every metric worse than its baseline by more
  than the tolerance; a row whose resolution or reference differs from the baseline's is listed as
  not compared, never as a regression.
- ``reports/baselines/<profile>/verification.json``: which verification checks passed, with their
  verdict (pass, fail, or scatter: the ensemble members of a chaotic solver on both sides of the
  bound, :mod:`workbench.verification`); a check that passed at the baseline and fails now (every
  member outside the bound) is a regression; one that passed and now lies within its scatter is
  drift, shown in the report, not a regression.
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from workbench.files import atomic_write_csv, atomic_write_json, records_dir
from workbench.rundir.directory import format_resolution, git_commit

HISTORY_DIR = records_dir() / "history"
BASELINE_DIR = records_dir() / "baselines"
HISTORY_COLUMNS = ["recorded", "git_commit", "profile", "case", "probe", "solver", "resolution", "reference", "metric",
                   "value"]
#: metrics tracked, with the tolerance a baseline allows (absolute, in the metric's unit);
#: all are "lower is better": they regress when they grow
TRACKED = {
    "mean_abs_peak_error_pct": 5.0,
    "mean_abs_timing_error_ms": 10.0,
    "nrms": 0.02,
    "hf_energy_share": 0.05,
    # impulse of the matched impacts (signals/impact_measures.py), %
    "mean_abs_impulse_error_pct": 10.0,
    # Sprague-Geers comprehensive error over the whole record (0 = identical)
    "sg_c": 0.05,
}
VERIFICATION_BASELINE = "verification.json"


def metric_rows(metrics: dict[str, Any]) -> list[dict[str, Any]]:
    """Flatten one case's metrics.json into (case, probe, solver, metric, value) rows with their keys.

    Only complete runs are tracked: an incomplete run (shown in the report) is not a figure to
    compare commits by."""
    rows = []
    runs = metrics.get("runs", {})
    profile = metrics.get("profile") or "default"
    for probe, pm in metrics["probes"].items():
        for solver, sm in pm["solvers"].items():
            run = runs.get(solver, {})
            if run.get("status", "complete") != "complete":
                continue
            for metric in TRACKED:
                value = sm["summary"].get(metric)
                if value is not None:
                    rows.append({"case": metrics["case"], "probe": probe, "solver": solver, "metric": metric,
                                 "value": float(value), "profile": profile,
                                 "resolution": format_resolution(run.get("resolution")),
                                 "reference": pm.get("reference_identity") or pm.get("reference", "")})
    return rows


def load_history(history_dir: Path = HISTORY_DIR) -> pd.DataFrame:
    f = Path(history_dir) / "metrics.csv"
    if not f.is_file():
        return pd.DataFrame(columns=HISTORY_COLUMNS)
    df = pd.read_csv(f, dtype={"resolution": str, "reference": str, "profile": str}, keep_default_na=False)
    if "profile" not in df:  # rows recorded before the history knew profiles: default runs
        df["profile"] = "default"
    for c in HISTORY_COLUMNS:
        if c not in df:
            df[c] = ""
    df["value"] = pd.to_numeric(df["value"], errors="coerce")
    return df[HISTORY_COLUMNS]


def record_history(all_metrics: list[dict[str, Any]], history_dir: Path = HISTORY_DIR,
                   commit: str | None = None) -> pd.DataFrame:
    commit = commit or git_commit() or "uncommitted"
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    new = pd.DataFrame([{"recorded": now, "git_commit": commit, **r} for m in all_metrics for r in metric_rows(m)],
                       columns=HISTORY_COLUMNS)
    old = load_history(history_dir)
    keys = {(m["case"], m.get("profile") or "default") for m in all_metrics}
    if len(old):
        same = old.apply(lambda r: r["git_commit"] == commit and (r["case"], r["profile"]) in keys, axis=1)
        old = old[~same.astype(bool)]
    hist = pd.concat([old, new], ignore_index=True) if len(old) else new
    atomic_write_csv(Path(history_dir) / "metrics.csv", hist, float_format="%.6g")
    return hist


VERIFICATION_HISTORY = "verification.csv"
VERIFICATION_COLUMNS = ["recorded", "git_commit", "profile", "solver", "check", "value", "bound", "passed"]


def record_verification_history(rows: list[dict[str, Any]], profile: str, history_dir: Path = HISTORY_DIR,
                                commit: str | None = None) -> Path:
    """Append every verification value (passing ones too) to ``history/verification.csv``, one row per
    (commit, profile, solver, check); a new record of the same commit and profile replaces the old."""
    commit = commit or git_commit() or "uncommitted"
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    new = pd.DataFrame([{"recorded": now, "git_commit": commit, "profile": profile,
                         **{k: r.get(k) for k in ("solver", "check", "value", "bound", "passed")}} for r in rows],
                       columns=VERIFICATION_COLUMNS)
    path = Path(history_dir) / VERIFICATION_HISTORY
    old = pd.read_csv(path) if path.is_file() else pd.DataFrame(columns=VERIFICATION_COLUMNS)
    if len(old):
        old = old[~((old["git_commit"] == commit) & (old["profile"] == profile))]
    atomic_write_csv(path, pd.concat([old, new], ignore_index=True) if len(old) else new, float_format="%.6g")
    return path


def baseline_path(case: str, baseline_dir: Path = BASELINE_DIR, profile: str = "default") -> Path:
    return Path(baseline_dir) / profile / f"{case}.json"


def write_baseline(metrics: dict[str, Any], baseline_dir: Path = BASELINE_DIR) -> Path:
    rows = metric_rows(metrics)
    path = baseline_path(metrics["case"], baseline_dir, metrics.get("profile") or "default")
    atomic_write_json(path, {"case": metrics["case"], "profile": metrics.get("profile") or "default",
                             "content_hash": metrics["content_hash"], "git_commit": git_commit(),
                             "tolerances": TRACKED, "metrics": rows})
    return path


@dataclass
class BaselineComparison:
    baseline: Path | None
    regressions: list[str] = field(default_factory=list)
    #: rows that could not be compared (other resolution or reference, solver not run now)
    not_compared: list[str] = field(default_factory=list)


def compare_with_baseline(metrics: dict[str, Any], baseline_dir: Path = BASELINE_DIR) -> BaselineComparison:
    """This case's metrics against the baseline of its profile (nothing to compare without one)."""
    profile = metrics.get("profile") or "default"
    path = baseline_path(metrics["case"], baseline_dir, profile)
    if not path.is_file():
        return BaselineComparison(None)
    base = json.loads(path.read_text())
    out = BaselineComparison(path)
    case = metrics["case"]
    if base.get("content_hash") != metrics["content_hash"]:
        out.not_compared.append(f"{case}: baseline {path} was made for other case content; not compared")
        return out
    tol = base.get("tolerances", TRACKED)
    now = {(r["probe"], r["solver"], r["metric"]): r for r in metric_rows(metrics)}
    solvers_now = {s for pm in metrics["probes"].values() for s in pm["solvers"]}
    for r in base["metrics"]:
        key = (r["probe"], r["solver"], r["metric"])
        label = f"{case} {r['probe']} {r['solver']}: {r['metric']}"
        if r["solver"] not in solvers_now:
            out.not_compared.append(f"{label}: solver not in this report")
            continue
        if key not in now:
            out.regressions.append(f"{label} missing (baseline {r['value']:.4g})")
            continue
        cur = now[key]
        for k in ("resolution", "reference"):
            if str(r.get(k, "")) != str(cur.get(k, "")):
                out.not_compared.append(f"{label}: {k} {cur.get(k) or '-'} here, {r.get(k) or '-'} in the baseline")
                break
        else:
            if cur["value"] > r["value"] + tol.get(r["metric"], 0.0):
                out.regressions.append(f"{label} {cur['value']:.4g} > baseline {r['value']:.4g} + "
                                       f"{tol.get(r['metric'], 0.0):g}")
    return out


def check_baseline(metrics: dict[str, Any], baseline_dir: Path = BASELINE_DIR) -> list[str]:
    """Regressions of this case's metrics against its baseline (empty when none or no baseline)."""
    return compare_with_baseline(metrics, baseline_dir).regressions


def write_verification_baseline(rows: list[dict[str, Any]], profile: str, baseline_dir: Path = BASELINE_DIR) -> Path:
    path = Path(baseline_dir) / profile / VERIFICATION_BASELINE
    atomic_write_json(path, {"profile": profile, "git_commit": git_commit(),
                             "rows": [{k: r.get(k) for k in ("solver", "check", "value", "bound", "passed", "verdict",
                                                              "value_range", "n_members", "n_inside") if k in r}
                                      for r in rows]})
    return path


def verification_tolerance(baseline_value: float, bound: float) -> float:
    """How much worse than its baseline value a check that failed there may get before it counts as a
    regression: the larger of its bound and the baseline value itself (i.e. a failing check may not
    more than double, nor grow by more than its bound). Why so wide: the chaotic schemes' values move
    that much between two runs of the same code (mps-traditional's dam break 7.4 and 15.5 %, README),
    and a tighter tolerance would make CI's quick plan fail on noise; a scheme that breaks (the
    issue's 17 -> 40 %) is still caught."""
    return max(float(bound), abs(float(baseline_value)))


def check_verification_baseline(rows: list[dict[str, Any]], profile: str,
                                baseline_dir: Path = BASELINE_DIR) -> list[str]:
    """Regressions of the verification checks against the baseline of the profile: a check that
    passed there and fails now, and a check that failed there and is now worse by more than
    :func:`verification_tolerance` (every value is an error, larger is worse)."""
    from workbench.verification import row_verdict

    out = []
    for b, cur in _against_baseline(rows, profile, baseline_dir):
        value = "not measured" if cur.get("value") is None else f"{cur['value']:.4g}"
        was, now = row_verdict(b), row_verdict(cur)
        if was == "pass" and now == "fail":
            out.append(f"verification {b['check']} / {b['solver']}: passed at the baseline "
                       f"({b.get('value')}), fails now ({value}, bound {cur.get('bound')}"
                       + (f"; {cur['n_inside']} of {cur['n_members']} members inside" if cur.get("n_members") else "")
                       + ")")
        elif (was in ("fail", "scatter") and now in ("fail", "scatter") and _number(b.get("value"))
              and _number(b.get("bound")) and (cur.get("value") is None or cur["value"] > _worst_allowed(b))):
            tol = verification_tolerance(b["value"], b["bound"])
            out.append(f"verification {b['check']} / {b['solver']}: failed at the baseline ({b['value']:.4g}) and is "
                       f"worse now ({value}) by more than its tolerance ({tol:.4g}: the larger of the bound and the "
                       "baseline value" + (f"; and above every member of the baseline's ensemble, up to "
                                           f"{b['value_range'][1]:.4g}" if _ensemble_range(b) else "") + ")")
    return out


def _ensemble_range(row: dict[str, Any]) -> list[float] | None:
    r = row.get("value_range")
    return r if isinstance(r, (list, tuple)) and len(r) == 2 and all(_number(v) for v in r) else None


def _worst_allowed(b: dict[str, Any]) -> float:
    """The largest value a check that failed at the baseline may take now: its tolerance above the
    baseline value, and where the baseline was an ensemble, at least its worst member. Why: the value
    of an ensemble row is its members' median, and on a record that is not a clean measurement (the
    traditional scheme's free sloshing: members 0.07-15 %) the median of four moves across the
    members' range between machines; a median inside the range the baseline's own members span is
    the same scheme, not a regression."""
    limit = b["value"] + verification_tolerance(b["value"], b["bound"])
    spread = _ensemble_range(b)
    return max(limit, float(spread[1])) if spread else limit


def verification_drift(rows: list[dict[str, Any]], profile: str, baseline_dir: Path = BASELINE_DIR) -> list[str]:
    """Passing checks whose value moved against the baseline (tracked, not a regression): one line each
    where the value is worse by more than half its bound's room, so a slow drift shows before it fails,
    and one where a check that passed now lies within its ensemble's scatter."""
    from workbench.verification import row_verdict

    out = []
    for b, cur in _against_baseline(rows, profile, baseline_dir):
        if row_verdict(b) == "pass" and row_verdict(cur) == "scatter":
            lo, hi = cur["value_range"]
            out.append(f"verification {b['check']} / {b['solver']}: passed at the baseline ({b.get('value')}), now "
                       f"{cur['n_inside']} of {cur['n_members']} ensemble members inside the bound ({lo:.4g}-{hi:.4g}, "
                       f"bound {b['bound']:g}): the bound lies within the solver's scatter")
            continue
        if (not b.get("passed") or not cur.get("passed") or not _number(b.get("value"))
                or not _number(cur.get("value")) or not _number(b.get("bound"))):
            continue
        if cur["value"] - b["value"] > 0.5 * (b["bound"] - b["value"]):
            out.append(f"verification {b['check']} / {b['solver']}: still passes, but {cur['value']:.4g} against "
                       f"{b['value']:.4g} at the baseline (bound {b['bound']:g})")
    return out


def _against_baseline(rows: list[dict[str, Any]], profile: str, baseline_dir: Path):
    """(baseline row, current row) of every check in both the profile's verification baseline and ``rows``."""
    path = Path(baseline_dir) / profile / VERIFICATION_BASELINE
    if not path.is_file():
        return []
    now = {(r["solver"], r["check"]): r for r in rows}
    return [(b, now[(b["solver"], b["check"])]) for b in json.loads(path.read_text()).get("rows", [])
            if (b["solver"], b["check"]) in now]


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v
