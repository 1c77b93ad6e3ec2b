"""Line up every run of one case with the experiment (or, without one, with a reference solver).

Per probe:

1. **Reference.** The experiment curve for the probe if the case has one; otherwise the run of the
   present solver with the lowest ``reference_rank`` (:func:`workbench.solvers.registry.reference_order`:
   OpenFOAM first, the independent cross-check), and the report says so plainly.
2. **Like for like.** When the reference is a min/max envelope over windows of width w (SPHERIC),
   each simulated series is reduced to the same windows (:func:`window_extremes`), so that a peak
   compares with a peak of the same time resolution.
3. **Reference impacts.** The stored impact peaks of the experiment, else the impact detector of
   :mod:`workbench.compare.peaks` on the reference.
4. **Simulated impacts.** For reference impact i at t_i, the simulated impact is the maximum of the
   simulated series within t_i +- W, W = a quarter of the reference's dominant period (or half the
   detector's event separation). A maximum on the window's edge is no impact (the series is still
   rising or falling there): the impact counts as missed. Peak ratio = p_sim / p_ref; timing
   error = t_sim - t_i.
5. **Impulse and rise time** of each matched impact (:mod:`workbench.signals.impact_measures`):
   the excess over the detector's quiet level (running median over the reference detector's level
   window, computed on each signal), the reference's impact window (the excursion of its excess
   above zero around its peak, within t_i +- W), and for the solver the same window moved with its
   peak (so both impulses cover the same length of time; the timing error is reported on its own);
   the integral of each excess over its window (the pressure impulse) and the 10-90 % rise time. Against an envelope both are measured on the
   envelope mid-line (p_min + p_max) / 2 of the experiment and of the solver's reduced series, at the
   matched peak's window; the peak ratio stays on p_max.
6. **Sprague-Geers** M, P, C of the solver against the reference over the whole record (on the
   reference's samples, mid-line for envelopes) and over each reference impact window.
7. **The experiment's scatter** (:mod:`.ensembles`, :mod:`.register_scores`). Where the source holds
   an impact register for the probe (peaks of repeated experiments), each run's own largest
   pressure in each impact (its interval maxima, not its samples) is placed in the register: its
   percentile, whether it lies in the central 95 % band, its distance from the median in IQRs; the
   run's ensemble members (if any were run) give the spread of the solver's own peaks, compared with
   the register (Mann-Whitney U, ratio of medians with a bootstrap interval). The timing, impulse,
   rise time and Sprague-Geers figures stay against the single record: only a time series has them.
8. **Whole-record figures.** RMS difference and correlation against the reference (envelope mid-line
   for envelopes), the best time lag within +-0.25 s by cross-correlation, and the share of
   fluctuation energy above 50 Hz (the paper's 'high-frequency oscillation').

The result is plain JSON (``metrics.json``): nothing here reaches back into solvers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from workbench.model.case import Case
from workbench.rundir.directory import RunRecord, find_runs, format_resolution
from workbench.solvers.registry import reference_order, report_rank
from workbench.signals.impact_measures import ImpactMeasures, sprague_geers
from workbench.signals.measures import best_lag, error_norms, high_frequency_share, resample

# a run's signals and the matching of their impacts (shared with the convergence study)
from .ensembles import find_members, impact_peaks, member_impacts, member_index, register_rows
from .impacts import (Signal, _experiment_signal, _like_reference, _match_impacts, _reference_impacts,
                      _run_signals, reference_measures)

MAX_LAG_S = 0.25
HF_CUTOFF_HZ = 50.0


@dataclass
class ProbeComparison:
    probe: str
    assumed: bool
    note: str
    reference: Signal | None
    reference_kind: str  # "experiment" | "solver:<name>" | "none"
    signals: dict[str, Signal]
    reference_impacts: pd.DataFrame | None = None
    detector: str = ""
    #: the reference's impact measures (impulse, rise time, window) per reference impact
    reference_measures: list[ImpactMeasures | None] = field(default_factory=list)
    #: half-width W of the matching window (s) and the quiet level's running-median window (s)
    half_window: float | None = None
    level_window: float | None = None
    impacts: dict[str, pd.DataFrame] = field(default_factory=dict)
    summary: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: the experiment's impact register of this probe (peaks of repeated experiments), or None
    register: Any = None
    #: per solver: its own largest pressure per reference impact (:func:`.ensembles.impact_peaks`)
    own_peaks: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    #: per solver: its ensemble members' impacts (member 0, the run itself, first); [] without members
    members: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    #: per solver: one row per register impact (:func:`.ensembles.register_rows`)
    register_rows: dict[str, list[dict[str, Any]]] = field(default_factory=dict)


def latest_runs(case: Case, runs_root: Path | None = None, include_incomplete: bool = True,
                profile: str | None = None) -> dict[str, RunRecord]:
    """The newest complete run of each solver whose case content matches ``case`` exactly (and, when
    ``profile`` is given, that was run with that settings profile: quick runs are reported with quick
    runs, default with default).

    A solver with no complete run is represented by the failed run that wrote probe samples
    furthest in simulated time (the newest of those on a tie; ``include_incomplete``): the samples
    it reached are real, and the report marks the run INCOMPLETE with its failure time and error,
    so a crash late in a long run is not invisible, and a newer run that failed sooner does not hide
    an older one that got further."""
    found: dict[str, RunRecord] = {}
    overridden: dict[str, RunRecord] = {}
    #: ensemble members (perturbed copies): a solver's run only where it has no other
    members: dict[str, RunRecord] = {}
    partial: dict[str, RunRecord] = {}
    for rec in find_runs(runs_root, case=case.name, complete_only=False):
        if rec.meta.get("case", {}).get("content_hash") != case.content_hash():
            continue
        if profile is not None and rec.meta.get("profile", "default") != profile:
            continue
        if rec.complete:
            # a run with the profile's own settings (the plan's) before one with overrides (a
            # convergence study's finer grid, a --set experiment, a run of older defaults),
            # whichever is newer, and an ensemble member only last
            if member_index(rec):
                members.setdefault(rec.solver, rec)
            else:
                (found if rec.uses_profile_settings else overridden).setdefault(rec.solver, rec)
        elif include_incomplete and rec.status == "failed" and _has_samples(rec):
            best = partial.get(rec.solver)
            if best is None or _reached(rec) > _reached(best):  # newest first: ties keep the newer
                partial[rec.solver] = rec
    for solver, rec in list(overridden.items()) + list(members.items()) + list(partial.items()):
        found.setdefault(solver, rec)
    return {s: found[s] for s in sorted(found, key=report_rank)}


def _reached(rec: RunRecord) -> float:
    t = rec.meta.get("failed_time")
    return float(t) if isinstance(t, (int, float)) else 0.0


def _has_samples(rec: RunRecord) -> bool:
    try:
        return len(rec.probes()) > 1
    except (FileNotFoundError, ValueError, KeyError):
        return False


def run_status(rec: RunRecord) -> str:
    """'complete', or 'INCOMPLETE: ...' with how far a failed run got and why it stopped."""
    if rec.complete:
        return "complete"
    reached = rec.meta.get("failed_time")
    where = f"stopped at t = {reached:g} s" if isinstance(reached, (int, float)) else "stopped early"
    return f"INCOMPLETE ({where}): {rec.meta.get('error') or rec.status}"


def _summary(matched: pd.DataFrame, sig: Signal, ref: Signal, raw: Signal) -> dict[str, Any]:
    out: dict[str, Any] = {"n_impacts": int(len(matched)), "n_matched": int(matched["p"].notna().sum())}
    if len(matched) and matched["p"].notna().any():
        out.update(
            mean_peak_ratio=float(matched["peak_ratio"].mean()),
            mean_abs_peak_error_pct=float(matched["peak_error_pct"].abs().mean()),
            max_abs_peak_error_pct=float(matched["peak_error_pct"].abs().max()),
            mean_abs_timing_error_ms=float(matched["timing_error_ms"].abs().mean()),
            mean_timing_error_ms=float(matched["timing_error_ms"].mean()),
        )
        if matched["impulse_error_pct"].notna().any():
            out.update(mean_abs_impulse_error_pct=float(matched["impulse_error_pct"].abs().mean()),
                       mean_impulse_ratio=float(matched["impulse_ratio"].mean()))
        if matched["rise_time_ms"].notna().any():
            out["mean_rise_time_ms"] = float(matched["rise_time_ms"].mean())
        if matched["rise_time_ref_ms"].notna().any():
            out["mean_rise_time_ref_ms"] = float(matched["rise_time_ref_ms"].mean())
    out.update(error_norms(ref.t, ref.mid, sig.t, sig.mid))
    out.update(sprague_geers(ref.t, ref.mid, resample(sig.t, sig.mid, ref.t)))
    lag, corr = best_lag(ref.t, ref.mid, sig.t, sig.mid, MAX_LAG_S)
    out.update(best_lag_ms=1000 * lag if np.isfinite(lag) else None, correlation_at_best_lag=corr)
    out["hf_energy_share"] = high_frequency_share(raw.t, raw.p, HF_CUTOFF_HZ)
    out["max_p"] = float(np.max(raw.p))
    return out


def pooled_high_frequency_share(case: Case, rec: RunRecord, t_from: float = 0.0) -> float | None:
    """The share of a run's pressure fluctuation energy above ``HF_CUTOFF_HZ``, pooled over every
    probe of the case (:func:`workbench.signals.measures.high_frequency_share`), from ``t_from`` on:
    the report's one index of high-frequency (particle) noise per run, and the one the tests of the
    MPS schemes assert on. None when the run has no probe samples there."""
    df = rec.probes()
    window = df[df["t"] >= t_from]
    names = [n for n in case.probe_names if n in window]
    if len(window) < 8 or not names:
        return None
    share = high_frequency_share(window["t"].to_numpy(), [window[n].to_numpy() for n in names], HF_CUTOFF_HZ)
    return float(share) if np.isfinite(share) else None


def compare_probe(case: Case, probe_name: str, runs: dict[str, RunRecord], experiment,
                  members: dict[str, list[RunRecord]] | None = None) -> ProbeComparison:
    probe = next(p for p in case.probes if p.name == probe_name)
    signals = _run_signals(runs, probe_name)
    ref = _experiment_signal(experiment, probe_name)
    ref_kind = "experiment" if ref is not None else "none"
    if ref is None:
        for name in reference_order():
            if name in signals:
                ref, ref_kind = signals[name], f"solver:{name}"
                break
    pc = ProbeComparison(probe_name, probe.assumed, probe.note, ref, ref_kind, signals)
    pc.register = experiment.register_for(probe_name) if experiment is not None else None
    if ref is None:
        return pc
    impacts, detector, half_window, level_window = _reference_impacts(ref, experiment, probe_name)
    pc.reference_impacts, pc.detector = impacts, detector + f"; matching window +-{half_window:.3g} s"
    pc.half_window, pc.level_window = half_window, level_window
    pc.reference_measures = reference_measures(ref, impacts, half_window, level_window)
    for label, sig in signals.items():
        if ref_kind == f"solver:{label}":
            if pc.register is not None:  # a register without a curve: the reference solver is scored too
                own = impacts.rename(columns={"t": "t_ref"}).assign(impulse=np.nan)
                _scatter(pc, label, runs[label], own, (members or {}).get(label, []))
            continue
        like = _like_reference(sig, ref)
        matched = _match_impacts(impacts, like, half_window, ref, pc.reference_measures, level_window)
        pc.impacts[label] = matched
        pc.summary[label] = _summary(matched, like, ref, sig)
        _scatter(pc, label, runs[label], matched, (members or {}).get(label, []))
    return pc


def _scatter(pc: ProbeComparison, label: str, rec: RunRecord, matched: pd.DataFrame,
             members: list[RunRecord]) -> None:
    """Step 7: the run's own impact peaks, its members' and the register rows."""
    pc.own_peaks[label] = impact_peaks(rec, pc.probe, matched, pc.half_window)
    pc.members[label] = (member_impacts(members, pc.probe, pc, rec, pc.own_peaks[label]) if len(members) > 1
                         else [])
    if pc.register is not None:
        pc.register_rows[label] = register_rows(pc, label, pc.own_peaks[label], pc.members[label], pc.register)


@dataclass
class CaseComparison:
    case: Case
    runs: dict[str, RunRecord]
    experiment: Any
    probes: list[ProbeComparison]
    profile: str | None = None
    #: grid convergence studies of this case found under the run root (compare/convergence.py)
    studies: list[dict[str, Any]] = field(default_factory=list)
    #: ASME V&V 20 rows against the experiment (compare/validation_uncertainty.py)
    validation: list[dict[str, Any]] = field(default_factory=list)
    #: per run, its pooled high-frequency share (:func:`pooled_high_frequency_share`), measured once
    pooled_hf: dict[str, float | None] = field(default_factory=dict)
    #: per solver, the run directories of its ensemble (the run itself alone without members)
    members: dict[str, list[str]] = field(default_factory=dict)

    def reference_identity(self, pc: ProbeComparison) -> str:
        """What a probe's figures were measured against: 'experiment', or 'solver@resolution' (a baseline
        is comparable only with figures measured against the same reference)."""
        if not pc.reference_kind.startswith("solver:"):
            return pc.reference_kind
        name = pc.reference_kind.split(":", 1)[1]
        res = self.runs[name].resolution if name in self.runs else None
        return f"{name}@{format_resolution(res)}" if res is not None else name

    def to_json(self) -> dict[str, Any]:
        exp = self.experiment
        return {
            "case": self.case.name,
            "content_hash": self.case.content_hash(),
            "profile": self.profile,
            "experiment": None if exp is None else {"folder": str(exp.folder), "citation": exp.citation},
            "experiment_note": self.case.experiment.note,
            "validation": [_clean(r) for r in self.validation],
            "convergence_studies": [{"path": d.get("path"), "solver": d.get("solver"), "profile": d.get("profile"),
                                     "spacings": d.get("spacings"), "summary": d.get("summary")}
                                    for d in self.studies],
            "ensembles": {s: paths for s, paths in self.members.items() if len(paths) > 1},
            "runs": {s: {"run_dir": str(r.path), "status": run_status(r), "resolution": r.resolution,
                         "counts": r.meta.get("counts"), "steps": r.meta.get("steps"),
                         "wall_time_s": r.meta.get("wall_time_s"), "git_commit": r.meta.get("git_commit"),
                         "settings": r.meta.get("settings"),
                         "pooled_hf_energy_share": _round(self.pooled_hf.get(s))}
                     for s, r in self.runs.items()},
            "probes": {
                pc.probe: {
                    "assumed": pc.assumed, "note": pc.note, "reference": pc.reference_kind,
                    "reference_identity": self.reference_identity(pc), "detector": pc.detector,
                    "reference_impacts": [] if pc.reference_impacts is None
                    else _records(reference_impact_table(pc)),
                    "solvers": {label: {"summary": _clean(pc.summary[label]), "impacts": _records(df),
                                        "own_peaks": [_clean(r) for r in pc.own_peaks.get(label, [])],
                                        "members": [{**m, "impacts": [_clean(r) for r in m["impacts"]]}
                                                    for m in pc.members.get(label, [])]}
                                for label, df in pc.impacts.items()},
                    "register": None if pc.register is None else {
                        "name": pc.register.name, "file": str(pc.register.file),
                        "repetitions": pc.register.n_repetitions, "conversion": pc.register.conversion(),
                        "rows": {label: _deep_clean(rows) for label, rows in pc.register_rows.items()}},
                } for pc in self.probes
            },
        }


def reference_impact_table(pc: ProbeComparison) -> pd.DataFrame:
    """The reference impacts with their impulse (Pa s), rise time (ms) and impact window (s)."""
    df = pc.reference_impacts.copy()
    measures = pc.reference_measures or [None] * len(df)
    df["impulse"] = [m.impulse if m else np.nan for m in measures]
    df["rise_time_ms"] = [1000 * m.rise_time if m else np.nan for m in measures]
    df["window_start"] = [m.window.start if m else np.nan for m in measures]
    df["window_end"] = [m.window.end if m else np.nan for m in measures]
    df["window_clipped"] = [bool(m.window.clipped) if m else False for m in measures]
    return df


def _round(v: float | None) -> float | None:
    return None if v is None else round(v, 6)


def _records(df: pd.DataFrame) -> list[dict]:
    return [_clean(r) for r in df.to_dict(orient="records")]


def _deep_clean(v):
    """JSON-ready: numpy numbers as Python ones, non-finite as None, in nested dicts and lists."""
    if isinstance(v, dict):
        return {k: _deep_clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_deep_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return None if not np.isfinite(v) else round(float(v), 6)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _clean(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, (np.floating, float)):
            v = None if not np.isfinite(v) else round(float(v), 6)
        elif isinstance(v, np.integer):
            v = int(v)
        out[k] = v
    return out


def compare_case(case: Case, runs: dict[str, RunRecord] | None = None, experiment=None,
                 runs_root: Path | None = None, profile: str | None = None) -> CaseComparison:
    """Compare every run of ``case`` (default: the newest matching run of each solver, of ``profile``
    when given)."""
    if runs is None:
        runs = latest_runs(case, runs_root, profile=profile)
    if experiment is None and case.experiment.source is not None:
        from workbench.experiment import experiment_for_case
        experiment = experiment_for_case(case)
    from .convergence import find_studies
    from .validation_uncertainty import validation_rows

    # the complete runs of the case, read once for every solver's members (the runs' own root by default)
    root = runs_root if runs_root is not None or not runs else next(iter(runs.values())).path.parent.parent
    complete = find_runs(root, case=case.name) if runs else []
    members = {solver: find_members(rec, candidates=complete) if rec.complete else [rec]
               for solver, rec in runs.items()}
    cmp = CaseComparison(case, runs, experiment,
                         [compare_probe(case, p.name, runs, experiment, members) for p in case.probes], profile)
    cmp.members = {solver: [str(r.path) for r in recs] for solver, recs in members.items()}
    cmp.studies = find_studies(case, runs_root)
    cmp.validation = validation_rows(cmp, cmp.studies)
    cmp.pooled_hf = {solver: pooled_high_frequency_share(case, rec) for solver, rec in runs.items()}
    return cmp
