"""Grid convergence: three resolutions of one solver on one case, the observed order, the Richardson
extrapolate and the grid convergence index (GCI) by the procedure of Celik et al. (2008),
"Procedure for estimation and reporting of uncertainty due to discretization in CFD applications",
J. Fluids Eng. 130, 078001.

For every scalar output (each impact's peak, impulse and time at each probe, measured exactly as the
comparison measures them, :mod:`workbench.compare.case_compare`; the free-sloshing period of a case
without impacts) with grid spacings h1 < h2 < h3 and values phi1, phi2, phi3 (1 = fine):

- eps21 = phi2 - phi1, eps32 = phi3 - phi2 and the convergence ratio R = eps21 / eps32 name the
  behaviour: 0 < R < 1 **monotonic convergence**, -1 < R < 0 **oscillatory convergence**, R >= 1
  **monotonic divergence**, R <= -1 **oscillatory divergence**; eps21 = eps32 = 0 is **converged**
  (identical values), eps21 = 0 alone **indeterminate**. Only monotonic convergence gets an order,
  an extrapolate and a GCI: the others are named as such, never forced into a number.
- the observed order p solves p = |ln|eps32 / eps21| + q(p)| / ln r21,
  q(p) = ln((r21^p - s) / (r32^p - s)), s = sign(eps32 / eps21) (Celik step 3, by fixed-point
  iteration; q = 0 for a constant ratio);
- the extrapolate phi_ext = (r21^p phi1 - phi2) / (r21^p - 1) (step 4);
- e_a21 = |(phi1 - phi2) / phi1|, e_ext21 = |(phi_ext - phi1) / phi_ext| and the fine-grid index
  GCI_fine21 = 1.25 e_a21 / (r21^p - 1) (step 5); GCI_fine32 likewise for the medium grid, and the
  asymptotic-range ratio GCI_fine32 / (r21^p GCI_fine21) (close to 1 in the asymptotic range).

Every grid i of a monotonic study also gets the Richardson estimate of its own error,
GCI_i = 1.25 |phi_i - phi_ext| / |phi_i| (for the fine grid this equals GCI_fine21), and the standard
numerical uncertainty of ASME V&V 20-2009, u_num = GCI |phi| / 1.15 (its conversion for a GCI with
the factor of safety 1.25).

:func:`run_convergence_study` runs (or reuses) the three runs and writes ``convergence.json`` and
``convergence.png`` under ``<runs root>/convergence/<case>/<solver>-<profile>-<key>/``;
:func:`find_studies` lists the studies of a case for the report.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from workbench.errors import InputError
from workbench.files import atomic_write_json, canonical_json
from workbench.model.case import Case
from workbench.rundir.directory import RunRecord, default_runs_root

#: Celik et al. (2008): the smallest refinement ratio between neighbouring grids
MIN_REFINEMENT_RATIO = 1.3
#: Roache's factor of safety for a three-grid study (Celik et al. 2008, step 5)
SAFETY_FACTOR = 1.25
#: ASME V&V 20-2009: u_num = GCI / 1.15 for a GCI computed with the factor of safety 1.25
GCI_TO_STANDARD_UNCERTAINTY = 1.15
#: an observed order above this is beyond the formal order of every scheme in the workbench (at most
#: second order in space): the study says so instead of trusting the number
SUSPICIOUS_ORDER = 4.0
STUDY_FILE = "convergence.json"
FIGURE_FILE = "convergence.png"

MONOTONIC = "monotonic convergence"
OSCILLATORY = "oscillatory convergence"
DIVERGENT = "monotonic divergence"
OSCILLATORY_DIVERGENT = "oscillatory divergence"
CONVERGED = "converged"
INDETERMINATE = "indeterminate"
MISSING = "not found on every grid"


@dataclass
class GridConvergence:
    """The three-grid result of one scalar output (module docstring for the definitions)."""

    quantity: str
    unit: str
    spacings: list[float]  # h1 < h2 < h3
    values: list[float | None]  # phi1, phi2, phi3
    kind: str
    ratio_r21: float
    ratio_r32: float
    convergence_ratio: float | None = None  # R = eps21 / eps32
    order: float | None = None
    extrapolated: float | None = None
    e_a21: float | None = None
    e_ext21: float | None = None
    gci_fine21: float | None = None
    gci_fine32: float | None = None
    asymptotic_ratio: float | None = None
    #: per grid (fine, medium, coarse): relative Richardson error estimate with the safety factor
    gci_by_grid: list[float | None] = field(default_factory=lambda: [None, None, None])
    note: str = ""

    def u_num(self, grid: int) -> float | None:
        """Standard numerical uncertainty (the quantity's unit) of grid 0, 1 or 2, or None."""
        g = self.gci_by_grid[grid] if self.gci_by_grid else None
        phi = self.values[grid]
        if g is None or phi is None:
            return None
        return g * abs(phi) / GCI_TO_STANDARD_UNCERTAINTY


def refinement_ratio(h_coarse: float, h_fine: float) -> float:
    """r = h_coarse / h_fine (Celik et al. 2008, step 2)."""
    return h_coarse / h_fine


def _order_q(p: float, r21: float, r32: float, s: float) -> float:
    """q(p) = ln((r21^p - s) / (r32^p - s)) (Celik et al. 2008, step 3)."""
    return math.log((r21 ** p - s) / (r32 ** p - s))


def observed_order(eps21: float, eps32: float, r21: float, r32: float, iterations: int = 200) -> float | None:
    """p = |ln|eps32 / eps21| + q(p)| / ln r21 by fixed-point iteration (Celik et al. 2008, step 3)."""
    s = math.copysign(1.0, eps32 / eps21)
    p = abs(math.log(abs(eps32 / eps21))) / math.log(r21)
    for _ in range(iterations):
        try:
            nxt = abs(math.log(abs(eps32 / eps21)) + _order_q(p, r21, r32, s)) / math.log(r21)
        except (ValueError, ZeroDivisionError, OverflowError):
            return None
        if abs(nxt - p) < 1e-12 * max(1.0, p):
            return nxt
        p = nxt
    return p if math.isfinite(p) else None


def richardson_extrapolate(phi1: float, phi2: float, r21: float, p: float) -> float:
    """phi_ext21 = (r21^p phi1 - phi2) / (r21^p - 1) (Celik et al. 2008, step 4)."""
    return (r21 ** p * phi1 - phi2) / (r21 ** p - 1.0)


def gci_fine(phi_fine: float, phi_coarse: float, r: float, p: float, safety: float = SAFETY_FACTOR) -> float:
    """GCI_fine = Fs |(phi_fine - phi_coarse) / phi_fine| / (r^p - 1) (Celik et al. 2008, step 5)."""
    return safety * abs((phi_fine - phi_coarse) / phi_fine) / (r ** p - 1.0)


def classify(eps21: float, eps32: float) -> tuple[str, float | None]:
    """(behaviour, R = eps21 / eps32) of three grid values (module docstring)."""
    if eps21 == 0 and eps32 == 0:
        return CONVERGED, None
    if eps32 == 0:
        return DIVERGENT, None  # the coarse pair agrees, the fine pair does not
    ratio = eps21 / eps32
    if ratio == 0:
        return INDETERMINATE, 0.0
    if 0 < ratio < 1:
        return MONOTONIC, ratio
    if -1 < ratio < 0:
        return OSCILLATORY, ratio
    return (DIVERGENT if ratio >= 1 else OSCILLATORY_DIVERGENT), ratio


def grid_convergence(quantity: str, unit: str, spacings, values, safety: float = SAFETY_FACTOR) -> GridConvergence:
    """The Celik et al. (2008) three-grid analysis of one output; spacings in any order."""
    order = np.argsort(np.asarray(spacings, dtype=float))
    h = [float(spacings[i]) for i in order]
    phi = [None if values[i] is None or not np.isfinite(values[i]) else float(values[i]) for i in order]
    r21, r32 = refinement_ratio(h[1], h[0]), refinement_ratio(h[2], h[1])
    out = GridConvergence(quantity, unit, h, phi, MISSING, r21, r32)
    if any(v is None for v in phi):
        return out
    phi1, phi2, phi3 = phi
    eps21, eps32 = phi2 - phi1, phi3 - phi2
    out.kind, out.convergence_ratio = classify(eps21, eps32)
    if out.kind == CONVERGED:
        out.gci_fine21 = 0.0
        out.gci_by_grid = [0.0, 0.0, 0.0]
        out.extrapolated = phi1
        out.note = "the three grids give the same value"
        return out
    if out.kind != MONOTONIC:
        out.note = {OSCILLATORY: "the values oscillate as the grid is refined: no order, extrapolate or GCI",
                    DIVERGENT: "the differences grow as the grid is refined: no order, extrapolate or GCI",
                    OSCILLATORY_DIVERGENT: "the values oscillate with growing differences: no order or GCI",
                    INDETERMINATE: "the fine and medium grids agree exactly but the coarse does not"}[out.kind]
        return out
    p = observed_order(eps21, eps32, r21, r32)
    if p is None or not p > 0:
        out.note = "the order iteration did not converge to a positive order"
        return out
    out.order = p
    ext = richardson_extrapolate(phi1, phi2, r21, p)
    out.extrapolated = ext
    if phi1 != 0:
        out.e_a21 = abs((phi1 - phi2) / phi1)
        out.gci_fine21 = gci_fine(phi1, phi2, r21, p, safety)
    if ext != 0:
        out.e_ext21 = abs((ext - phi1) / ext)
    if phi2 != 0:
        out.gci_fine32 = gci_fine(phi2, phi3, r32, p, safety)
        if out.gci_fine21:
            out.asymptotic_ratio = out.gci_fine32 / (r21 ** p * out.gci_fine21)
    out.gci_by_grid = [safety * abs(v - ext) / abs(v) if v != 0 else None for v in phi]
    if p > SUSPICIOUS_ORDER:
        out.note = (f"observed order {p:.3g} is above any scheme's here: the fine and medium values agree by "
                    "chance more likely than by convergence; read the GCI as unreliable")
    return out


# --------------------------------------------------------------------------------------------
# the scalar outputs of a run set
# --------------------------------------------------------------------------------------------


def _period_of(case: Case, record: RunRecord) -> float | None:
    """The free-sloshing period: a decaying-sinusoid fit over the last three quarters of the record
    (centre of mass x where the solver records it, else the lowest left minus right wall pressure)."""
    from workbench.signals.measures import oscillation_period

    com = record.centre_of_mass()
    if com is not None:
        t, x = com["t"].to_numpy(), com["x_m"].to_numpy()
    else:
        left = [p for p in case.probes if p.wall == "left"]
        right = [p for p in case.probes if p.wall == "right"]
        if not left or not right:
            return None
        df = record.probes()
        lo_l, lo_r = min(left, key=lambda p: p.y), min(right, key=lambda p: p.y)
        t, x = df["t"].to_numpy(), (df[lo_l.name] - df[lo_r.name]).to_numpy()
    keep = t >= 0.25 * case.run.end_time
    fit = oscillation_period(t[keep], x[keep])
    return float(fit["period"]) if np.isfinite(fit["period"]) and fit["explained"] >= 0.5 else None


def study_quantities(case: Case, solver: str, records: list[RunRecord], experiment=None) -> list[dict[str, Any]]:
    """Per scalar output: name, unit and its value on each record (None where not found).

    The impacts are the experiment's (when the case has a curve for the probe) or those the detector
    finds on the finest run; each run is matched and measured as the comparison does it."""
    from .impacts import (_experiment_signal, _like_reference, _match_impacts, _reference_impacts, _run_signals,
                          reference_measures)

    out: list[dict[str, Any]] = []
    any_impacts = False
    for probe in case.probes:
        signals = [_run_signals({solver: rec}, probe.name).get(solver) for rec in records]
        ref = _experiment_signal(experiment, probe.name)
        if ref is None:
            ref = signals[0]
        if ref is None or len(ref.t) < 8:
            continue
        impacts, _, half_window, level_window = _reference_impacts(ref, experiment, probe.name)
        if not len(impacts):
            continue
        any_impacts = True
        measures = reference_measures(ref, impacts, half_window, level_window)
        matched = []
        for sig in signals:
            if sig is None:
                matched.append(None)
                continue
            like = _like_reference(sig, ref)
            matched.append(_match_impacts(impacts, like, half_window, ref, measures, level_window))
        for k, imp in enumerate(impacts.itertuples()):
            for column, what, unit in (("p", "peak", "Pa"), ("impulse", "impulse", "Pa s"), ("t", "time", "s")):
                values = [None if m is None or not np.isfinite(m[column].iloc[k]) else float(m[column].iloc[k])
                          for m in matched]
                out.append({"quantity": f"{probe.name} impact {int(imp.impact)} {what}", "unit": unit,
                            "probe": probe.name, "impact": int(imp.impact), "measure": what, "values": values})
    if not any_impacts:
        values = [_period_of(case, rec) for rec in records]
        out.append({"quantity": "free-sloshing period", "unit": "s", "probe": None, "impact": None,
                    "measure": "period", "values": values})
    return out


def study_key(case: Case, solver: str, resolutions: list[float], profile: str) -> str:
    blob = canonical_json({"case": case.content_hash(), "solver": solver, "profile": profile,
                           "resolutions": [round(float(h), 9) for h in sorted(resolutions)]})
    return hashlib.sha256(blob.encode()).hexdigest()[:10]


def check_resolutions(resolutions) -> list[float]:
    """Three distinct positive resolutions, fine first, with refinement ratios of at least 1.3."""
    try:
        hs = sorted(float(h) for h in resolutions)
    except (TypeError, ValueError):
        raise InputError(None, "--resolutions", f"not numbers: {resolutions!r}", "three spacings in m") from None
    if len(hs) != 3 or hs[0] <= 0:
        raise InputError(None, "--resolutions", f"got {resolutions!r}", "three positive grid spacings in m")
    for fine, coarse in ((hs[0], hs[1]), (hs[1], hs[2])):
        if coarse / fine < MIN_REFINEMENT_RATIO:
            raise InputError(None, "--resolutions", f"refinement ratio {coarse:g} / {fine:g} = {coarse / fine:.3g}",
                             f">= {MIN_REFINEMENT_RATIO} between neighbouring grids (Celik et al. 2008)")
    return hs


def analyse(case: Case, solver: str, records: list[RunRecord], profile: str, experiment=None) -> dict[str, Any]:
    """The study's JSON document from three complete runs (fine first)."""
    hs = [r.resolution for r in records]
    quantities = study_quantities(case, solver, records, experiment)
    results = [grid_convergence(q["quantity"], q["unit"], hs, q["values"]) for q in quantities]
    kinds: dict[str, int] = {}
    for r in results:
        kinds[r.kind] = kinds.get(r.kind, 0) + 1
    return {
        "case": case.name, "content_hash": case.content_hash(), "solver": solver, "profile": profile,
        "method": "Celik et al. (2008), J. Fluids Eng. 130, 078001; u_num = GCI / 1.15 (ASME V&V 20-2009)",
        "safety_factor": SAFETY_FACTOR,
        "spacings": hs, "runs": [str(r.path) for r in records],
        "run_keys": [r.path.name for r in records],
        "wall_time_s": [r.meta.get("wall_time_s") for r in records],
        "counts": [r.meta.get("counts") for r in records],
        "summary": kinds,
        "quantities": [dict(asdict(r), probe=q["probe"], impact=q["impact"], measure=q["measure"])
                       for r, q in zip(results, quantities)],
    }


def write_study(doc: dict[str, Any], folder: Path, draw: Callable[[dict[str, Any]], Any] | None = None) -> Path:
    """``convergence.json`` in ``folder``, and the figure ``draw(doc)`` returns (a matplotlib figure;
    the caller passes the report's :func:`workbench.report.figures.convergence_figure`: the numbers
    are computed here, the picture belongs to the report)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / STUDY_FILE
    atomic_write_json(path, doc)
    if draw is None:
        return path
    try:
        fig = draw(doc)
        if fig is not None:
            fig.savefig(folder / FIGURE_FILE)
            import matplotlib.pyplot as plt

            plt.close(fig)
    except Exception as err:  # the numbers stand without the picture
        (folder / "figure_error.txt").write_text(f"{type(err).__name__}: {err}\n")
    return path


def study_folder(case: Case, solver: str, resolutions: list[float], profile: str, runs_root: Path | None) -> Path:
    root = Path(runs_root) if runs_root is not None else default_runs_root()
    return root / "convergence" / case.name / f"{solver}-{profile}-{study_key(case, solver, resolutions, profile)}"


def run_convergence_study(case: Case | str, solver: str, resolutions, runs_root: Path | None = None,
                          profile: str = "default", *, force: bool = False, show_progress: bool = True,
                          overrides: dict[str, Any] | None = None,
                          draw: Callable[[dict[str, Any]], Any] | None = None) -> Path:
    """Run (or reuse) ``solver`` on ``case`` at three resolutions and write the study (and its
    figure, by ``draw``: see :func:`write_study`); returns the path of its ``convergence.json``. A
    run that fails raises (its run directory says why)."""
    import sys

    from workbench.execution.runner import run_case
    from workbench.model.case import load_case

    if not isinstance(case, Case):
        case = load_case(case)
    hs = check_resolutions(resolutions)
    records = []
    for h in hs:
        outcome = run_case(case, solver, {**(overrides or {}), "resolution": h}, profile=profile,
                           runs_root=runs_root, force=force, show_progress=show_progress)
        if show_progress:
            print(f"convergence: {case.name}/{solver} at {h:g} m: "
                  f"{'reused' if outcome.reused else 'ran'} {outcome.path}", file=sys.stderr)
        records.append(outcome.record)
    experiment = None
    if case.experiment.source is not None:
        from workbench.experiment import experiment_for_case

        experiment = experiment_for_case(case)
    doc = analyse(case, solver, records, profile, experiment)
    return write_study(doc, study_folder(case, solver, hs, profile, runs_root), draw)


def load_study(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


def find_studies(case: Case, runs_root: Path | None = None) -> list[dict[str, Any]]:
    """Every convergence study of this case content under the run root (newest first), each with
    ``path`` and ``figure`` (None when absent) added."""
    root = Path(runs_root) if runs_root is not None else default_runs_root()
    found = []
    for f in sorted((root / "convergence" / case.name).glob(f"*/{STUDY_FILE}")):
        try:
            doc = load_study(f)
        except (OSError, ValueError):
            continue
        if doc.get("content_hash") != case.content_hash():
            continue
        fig = f.parent / FIGURE_FILE
        doc["path"] = str(f)
        doc["figure"] = str(fig) if fig.is_file() else None
        doc["_mtime"] = f.stat().st_mtime
        found.append(doc)
    return sorted(found, key=lambda d: -d.pop("_mtime"))


def numerical_uncertainty(studies: list[dict[str, Any]], solver: str, run_key: str, quantity: str) -> tuple[float | None, str]:
    """(u_num, where it comes from) of one output of one run: the run must be one of a study's grids."""
    for doc in studies:
        if doc.get("solver") != solver or run_key not in doc.get("run_keys", []):
            continue
        grid = doc["run_keys"].index(run_key)
        for q in doc["quantities"]:
            if q["quantity"] != quantity:
                continue
            gc = GridConvergence(**{k: q[k] for k in GridConvergence.__dataclass_fields__})
            u = gc.u_num(grid)
            grid_name = ("fine", "medium", "coarse")[grid]
            if u is None:
                return None, f"{gc.kind} in the study ({grid_name} grid of {Path(doc['path']).parent.name})"
            return u, f"GCI of the {grid_name} grid / 1.15 ({gc.kind}, p = {gc.order:.2f})" if gc.order else \
                f"{gc.kind} ({grid_name} grid)"
        return None, "the quantity is not in the study"
    return None, "no convergence study includes this run"
