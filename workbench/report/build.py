"""Build the validation report (HTML + PDF + metrics.json) from run directories and experiment curves.

The builder reads comparisons (:mod:`workbench.compare`), never solver internals. Output folder:

    index.html        the report (figures under figures/)
    report.pdf        the same figures and tables, one page each
    metrics.json      every case's comparison figures
    <case>/metrics.json
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jinja2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402

from workbench import __version__  # noqa: E402
from workbench.model.case import Case  # noqa: E402
from workbench.compare.case_compare import CaseComparison, compare_case, run_status  # noqa: E402
from .history import TRACKED, compare_with_baseline, load_history, record_history, write_baseline  # noqa: E402
from workbench.model.motion import TankMotion  # noqa: E402
from workbench.files import atomic_write_json, atomic_write_text  # noqa: E402
from workbench.rundir.directory import format_counts, format_resolution, git_commit  # noqa: E402
from workbench.solvers.base import INITIAL_WATER_TOLERANCE_PCT  # noqa: E402
from workbench.solvers.registry import report_rank  # noqa: E402
from workbench.verification import UNDECIDED_FACTOR, VERIFICATION_MEMBERS, row_verdict  # noqa: E402
from . import figures  # noqa: E402

TEMPLATES = Path(__file__).parent / "templates"


@dataclass
class ReportResult:
    folder: Path
    html: Path
    pdf: Path
    metrics: list[dict[str, Any]]
    regressions: list[str]


def _fmt(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, float):
        if v != v:
            return "-"
        return f"{v:.{digits}g}" if abs(v) < 10 ** digits else f"{v:.0f}"
    return str(v)


class _FigureSink:
    """Saves each figure as a PNG for the HTML and as a page of the PDF."""

    def __init__(self, folder: Path, pdf: PdfPages, pages: list[dict] | None = None):
        self.folder = folder
        self.pdf = pdf
        #: what each PDF page holds, in order (written as pdf_pages.json: the page check reads it)
        self.pages = pages if pages is not None else []
        (folder / "figures").mkdir(parents=True, exist_ok=True)

    def add(self, fig, name: str, caption: str) -> dict | None:
        if fig is None:
            return None
        rel = f"figures/{name}.png"
        fig.savefig(self.folder / rel)
        fig.text(0.01, 0.005, caption[:180], fontsize=6, color="0.3")
        self.pdf.savefig(fig)
        plt.close(fig)
        self.pages.append({"page": len(self.pages) + 1, "kind": "figure", "name": name, "file": rel,
                           "caption": caption})
        return {"file": rel, "caption": caption}

    def guarded(self, make, name: str, caption: str, notes: list[str]) -> dict | None:
        """``add(make(), ...)``, but a figure that cannot be made is a note, never a stop."""
        try:
            fig = make()
        except figures.NothingToShow as why:  # an empty figure is a one-line note, not empty axes
            plt.close("all")
            notes.append(f"{name}: {why}")
            return None
        except (Exception, SystemExit) as err:  # a broken run or file must not stop the report
            plt.close("all")
            notes.append(f"{name}: the figure could not be made ({type(err).__name__}: {err})")
            return None
        return self.add(fig, name, caption)

    def figure_page(self, fig, name: str, caption: str = "") -> None:
        if caption:
            fig.text(0.01, 0.005, caption[:180], fontsize=6, color="0.3")
        self.pdf.savefig(fig)
        plt.close(fig)
        self.pages.append({"page": len(self.pages) + 1, "kind": "figure", "name": name, "file": None,
                           "caption": name})


def _water_held(meta: dict) -> dict[str, Any]:
    """The run's initial water against the case's, where the solver records it (the MPS schemes:
    whole rows and columns of particles; details.initial_water): the table's text and its flag."""
    water = (meta.get("details") or {}).get("initial_water") or {}
    error = water.get("error_pct")
    if error is None:
        return {"water": "-", "water_off": False}
    return {"water": f"{error:+.1f} %", "water_off": abs(error) > INITIAL_WATER_TOLERANCE_PCT}


def _case_context(cmp: CaseComparison, sink: _FigureSink, folder: Path, interactive: bool = True) -> dict[str, Any]:
    from . import interactive as live

    case: Case = cmp.case
    m = TankMotion.from_case(case)
    exp = cmp.experiment
    notes: list[str] = []
    ctx: dict[str, Any] = {
        "name": case.name, "description": case.description, "motion": m.describe(),
        "water": (f"layer {case.water.depth:g} m deep" if case.water.depth is not None
                  else f"{len(case.water.boxes)} box(es), {case.water.area:g} m2"),
        "probes": case.probes,
        "experiment": None if exp is None else f"{exp.citation} ({exp.folder})",
        "experiment_note": case.experiment.note,
        "runs": [{"solver": f"{s} (imported)" if r.meta.get("imported") else s,  # workbench import: marked
                  "status": run_status(r), "resolution": format_resolution(r.resolution) or "-",
                  "counts": format_counts(r.meta.get("counts")), **_water_held(r.meta),
                  "steps": r.meta.get("steps"), "wall": r.meta.get("wall_time_s"),
                  "hf": _fmt(cmp.pooled_hf.get(s)),
                  "commit": (r.meta.get("git_commit") or "")[:12], "path": r.path} for s, r in cmp.runs.items()],
        "case_figures": [], "probe_sections": [], "late_figures": [], "snapshot_figures": [], "notes": notes,
        "validation": None, "studies": [],
    }
    f = sink.guarded(lambda: figures.motion_history(cmp), f"{case.name}_motion",
                     f"{case.name}: the prescribed tank motion every solver received.", notes)
    if f:
        ctx["case_figures"].append(f)
    for pc in cmp.probes:
        ref = ("experiment" if pc.reference_kind == "experiment"
               else f"solver {pc.reference_kind.split(':', 1)[1]} (no experiment curve for this probe)"
               if pc.reference_kind.startswith("solver:") else "none (no runs)")
        rows = []
        for label, s in pc.summary.items():
            rows.append({"solver": label, "n": f"{s.get('n_matched', 0)}/{s.get('n_impacts', 0)}",
                         "ratio": _fmt(s.get("mean_peak_ratio")), "err": _fmt(s.get("mean_abs_peak_error_pct")),
                         "maxerr": _fmt(s.get("max_abs_peak_error_pct")),
                         "terr": _fmt(s.get("mean_abs_timing_error_ms")),
                         "ierr": _fmt(s.get("mean_abs_impulse_error_pct")),
                         "rise": _fmt(s.get("mean_rise_time_ms")), "rise_ref": _fmt(s.get("mean_rise_time_ref_ms")),
                         "sgm": _fmt(s.get("sg_m"), 2), "sgp": _fmt(s.get("sg_p"), 2), "sgc": _fmt(s.get("sg_c"), 2),
                         "nrms": _fmt(s.get("nrms")),
                         "corr": _fmt(s.get("correlation")), "lag": _fmt(s.get("best_lag_ms")),
                         "hf": _fmt(s.get("hf_energy_share")), "maxp": _fmt(s.get("max_p"))})
        flag = " The probe position is ASSUMED." if pc.assumed else ""
        stem = f"{case.name}_{pc.probe}"
        figs = [
            sink.guarded(lambda: figures.pressure_panels(cmp, pc), f"{stem}_history",
                         f"{case.name} {pc.probe}: pressure history, one panel per solver with the reference "
                         f"({ref}) in each; shared axes; dashed lines = reference impacts.{flag}", notes),
            sink.guarded(lambda: figures.impact_zoom(cmp, pc), f"{stem}_zoom",
                         f"{case.name} {pc.probe}: the solvers over the largest reference impact, +-0.3 s "
                         f"(paper's Fig. 7; the traditional MPS is in the Fig. 2 overlay).{flag}", notes),
            sink.guarded(lambda: figures.scheme_overlay(cmp, pc), f"{stem}_schemes",
                         f"{case.name} {pc.probe}: traditional against present MPS with the reference "
                         f"(paper's Fig. 2).{flag}", notes),
            sink.guarded(lambda: figures.impact_errors(cmp, pc), f"{stem}_impacts",
                         f"{case.name} {pc.probe}: peak ratio, impulse ratio and timing error per impact against "
                         f"{ref}.{flag}", notes),
        ]
        live_fig = None
        if interactive:
            try:
                live_fig = live.write_probe_figure(folder, cmp, pc)
            except Exception as err:
                notes.append(f"{stem}: the zoomable figure could not be made ({type(err).__name__}: {err})")
        ref_table = []
        if pc.reference_impacts is not None:
            from workbench.compare.case_compare import reference_impact_table

            ref_table = reference_impact_table(pc).to_dict(orient="records")
        per_impact = []
        for label, df in pc.impacts.items():
            for r in df.to_dict(orient="records"):
                per_impact.append({"solver": label, **{k: _fmt(v) if isinstance(v, float) else v for k, v in r.items()}})
        register = _register_context(cmp, pc, sink, stem, notes) if pc.register is not None else None
        ctx["probe_sections"].append({
            "name": pc.probe, "assumed": pc.assumed, "detector": pc.detector,
            "reference": ref if pc.reference_kind != "experiment" else (
                f"experiment, the single record {Path(pc.reference.source).name}" + (
                    " (for timing, impulse, rise time and Sprague-Geers; the peaks are also scored against "
                    f"{pc.register.n_repetitions} repeated experiments below)" if pc.register is not None else "")),
            "ref_impacts": ref_table, "rows": rows, "figures": [f for f in figs if f], "live": live_fig,
            "per_impact": per_impact, "register": register, "ensembles": _ensemble_context(pc)})
    for t in case.run.snapshot_times:
        f = sink.guarded(lambda: figures.field_snapshots(cmp, t), f"{case.name}_field_{t:.4f}",
                         f"{case.name}: pressure field and free surface of every solver at t = {t:g} s (tank frame, "
                         "one colour scale, from the runs' VTU files).", notes)
        if f:
            ctx["snapshot_figures"].append(f)
        f = sink.guarded(lambda: figures.free_surfaces(cmp, t), f"{case.name}_surface_{t:.4f}",
                         f"{case.name}: free surface of every solver at t = {t:g} s (tank frame).", notes)
        if f:
            ctx["late_figures"].append(f)
    f = sink.guarded(lambda: figures.conservation(cmp), f"{case.name}_conservation",
                     f"{case.name}: water area change of the solvers that record it.", notes)
    if f:
        ctx["late_figures"].append(f)
    if cmp.validation:
        from workbench.compare.validation_uncertainty import experiment_uncertainty, validation_sentences

        fig = sink.guarded(lambda: figures.validation_figure(cmp), f"{case.name}_validation",
                           f"{case.name}: |S - D| per impact against the validation uncertainty u_val (ASME V&V 20).",
                           notes)
        u = experiment_uncertainty(exp)
        ctx["validation"] = {
            "rows": [{**r, "S": _fmt(r["S"]), "D": _fmt(r["D"]), "E": _fmt(r["E"]),
                      "E_pct": "-" if r["E_pct"] is None else f"{r['E_pct']:+.0f}", "u_num": _fmt(r["u_num"], 2), "u_D": _fmt(r["u_D"], 2),
                      "u_grid": _fmt(r.get("u_grid"), 2), "u_run": _fmt(r.get("u_run"), 2),
                      "u_val": _fmt(r["u_val"], 2)} for r in cmp.validation],
            "sentences": list(validation_sentences(cmp.validation, u.basis).values()),
            "basis": u.basis or "the experiment's source.toml gives no [details.standard_uncertainty]: u_D unknown",
            "figure": fig}
    for doc in cmp.studies:
        rel = None
        if doc.get("figure"):
            import shutil

            rel = f"figures/{case.name}_convergence_{Path(doc['path']).parent.name}.png"
            shutil.copyfile(doc["figure"], folder / rel)
            img = plt.imread(folder / rel)
            fig = plt.figure(figsize=(img.shape[1] / 110, img.shape[0] / 110), dpi=110)
            fig.figimage(img)
            sink.figure_page(fig, f"{case.name}_convergence_{Path(doc['path']).parent.name}",
                             f"{case.name} / {doc['solver']}: grid convergence study {doc['path']} (star = Richardson "
                             "extrapolate, bar = GCI of the fine grid).")
        ctx["studies"].append({"path": doc["path"], "solver": doc["solver"], "profile": doc["profile"],
                               "spacings": ", ".join(f"{1000 * h:.4g}" for h in doc["spacings"]),
                               "wall": sum(w for w in doc.get("wall_time_s", []) if w),
                               "summary": ", ".join(f"{k} {n}" for k, n in doc["summary"].items()),
                               "figure": rel, "quantities": [
                                   {"name": q["quantity"], "values": ", ".join(_fmt(v, 4) for v in q["values"]),
                                    "kind": q["kind"], "order": _fmt(q.get("order"), 3),
                                    "ext": _fmt(q.get("extrapolated"), 4),
                                    "gci": "-" if q.get("gci_fine21") is None else f"{100 * q['gci_fine21']:.3g} %",
                                    "note": q.get("note", "")}
                                   for q in doc["quantities"]]})
    return ctx


def _register_context(cmp: CaseComparison, pc, sink: _FigureSink, stem: str, notes: list[str]) -> dict[str, Any]:
    """The register table and figure of one probe: per impact the repetitions' statistics, and per
    solver its own peak, percentile, band verdict and IQR distance."""
    from workbench.experiment.register import FEW_REPETITIONS

    reg = pc.register
    fig = sink.guarded(lambda: figures.register_figure(cmp, pc), f"{stem}_register",
                       f"{cmp.case.name} {pc.probe}: each impact's peak in {reg.n_repetitions} repeated experiments "
                       f"({reg.name}) with every solver's own largest pressure (diamonds) and its ensemble members "
                       "(dashes); the packaged single record as a cross.", notes)
    stats, rows = [], []
    for k in reg.impacts:
        st = next((r["register"] for rows_ in pc.register_rows.values() for r in rows_ if r["impact"] == k), None)
        if st is not None:
            stats.append({"impact": k, "column": reg.columns[k - 1], **{key: _fmt(v, 4) for key, v in st.items()}})
    for label, rows_ in pc.register_rows.items():
        for r in rows_:
            scored = r.get("percentile") is not None
            rows.append({"solver": label, "impact": r["impact"], "peak": _fmt(r.get("peak"), 4),
                         "sampled": _fmt(r.get("sampled_peak"), 4), "from": r.get("peak_from", ""),
                         "percentile": f"{r['percentile']:.1f}" if scored else "-",
                         "inside": None if not scored else r["inside_band"],
                         "iqr": f"{r['iqr_distance']:+.2f}" if scored and r["iqr_distance"] == r["iqr_distance"] else "-",
                         "note": r.get("note", "")})
    return {"name": reg.name, "file": reg.file.name, "n": reg.n_repetitions, "conversion": reg.conversion(),
            "few": reg.n_repetitions < FEW_REPETITIONS, "stats": stats, "rows": rows, "figure": fig}


def _ensemble_context(pc) -> list[dict[str, Any]]:
    """Per solver with members and per impact: the members' spread, and (with a register) the
    two-sample comparison with the repeated experiments."""
    from workbench.compare.register_scores import MIN_FOR_INTERVAL, ensemble_spread

    out = []
    for label, members in pc.members.items():
        if len(members) < 2:
            continue
        register_rows = {r["impact"]: r for r in pc.register_rows.get(label, [])}
        impacts = sorted({i["impact"] for m in members for i in m["impacts"]})
        rows = []
        for k in impacts:
            peaks = [next((i["peak"] for i in m["impacts"] if i["impact"] == k), float("nan")) for m in members]
            sp = ensemble_spread(peaks)
            vs = (register_rows.get(k) or {}).get("members", {}).get("versus_register", {})
            rows.append({"impact": k, "n": sp["n"], "median": _fmt(sp.get("median"), 4), "min": _fmt(sp.get("min"), 4),
                         "max": _fmt(sp.get("max"), 4),
                         "spread": "-" if sp.get("relative_spread") is None else f"{100 * sp['relative_spread']:.1f} %",
                         "interval": (f"{sp['interval_lo']:.0f} - {sp['interval_hi']:.0f}" if "interval_lo" in sp
                                      else f"(N < {MIN_FOR_INTERVAL})"),
                         "mw_p": _fmt(vs.get("mann_whitney_p"), 2),
                         "ratio": (f"{vs['median_ratio']:.2f} [{vs['median_ratio_lo']:.2f}, {vs['median_ratio_hi']:.2f}]"
                                   if "median_ratio" in vs else "-")})
        out.append({"solver": label, "n": len(members), "rows": rows,
                    "members": [{"member": m["member"], "seed": m["seed"], "run_dir": m["run_dir"]} for m in members]})
    return out


def build_report(cases: list[Case], out_dir: Path, runs_root: Path | None = None, *,
                 profile: str | None = None, verification: list[dict[str, Any]] | None = None,
                 extra_regressions: list[str] | None = None, failed_runs: list[dict[str, Any]] | None = None,
                 history_dir: Path | None = None, baseline_dir: Path | None = None,
                 update_baseline: bool = False, record: bool = True, interactive: bool = True) -> ReportResult:
    """The report of ``cases`` from the newest complete runs (of ``profile`` when given).

    ``verification`` (rows of :func:`workbench.verification.verification_rows`) opens the report as
    its verification table; ``extra_regressions`` (e.g. verification checks that passed at the
    baseline) join the metric regressions; ``failed_runs`` are listed on the first page."""
    from workbench.files import records_dir

    # the records' folder read now, not at import: $WORKBENCH_RECORDS as it stands for this call
    history_dir = Path(history_dir) if history_dir else records_dir() / "history"
    baseline_dir = Path(baseline_dir) if baseline_dir else records_dir() / "baselines"
    global_notes: list[str] = []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    comparisons, broken = [], []
    for c in cases:
        try:
            comparisons.append(compare_case(c, runs_root=runs_root, profile=profile))
        except Exception as err:  # one case that cannot be compared must not stop the report of the others
            broken.append((c, f"{type(err).__name__}: {err}"))
    all_metrics = [c.to_json() for c in comparisons]
    for m in all_metrics:
        atomic_write_json(out_dir / m["case"] / "metrics.json", m)
    atomic_write_json(out_dir / "metrics.json", {"generated": _now(), "git_commit": git_commit(), "profile": profile,
                                                 "cases": all_metrics})

    baseline_checks = [compare_with_baseline(m, baseline_dir) for m in all_metrics]
    regressions = [r for b in baseline_checks for r in b.regressions] + list(extra_regressions or [])
    not_compared = [r for b in baseline_checks for r in b.not_compared]
    if update_baseline:
        for m in all_metrics:
            write_baseline(m, baseline_dir)
    history = record_history(all_metrics, history_dir) if record else load_history(history_dir)
    verification = list(verification or [])
    from .history import verification_drift

    drift = verification_drift(verification, profile or "default", baseline_dir)

    from .verdict import THRESHOLD_TEXT, case_verdict, verdict_figures

    verdicts = [case_verdict(c, verification) for c in comparisons]
    live = False
    if interactive:
        try:
            from .interactive import write_plotly_bundle

            write_plotly_bundle(out_dir)
            live = True
        except Exception as err:  # no plotly: the static figures still make the report
            global_notes.append(f"zoomable figures left out: {type(err).__name__}: {err}")
    pdf_path = out_dir / "report.pdf"
    tmp_pdf = out_dir / ".report.pdf.tmp"
    with PdfPages(tmp_pdf) as pdf:
        sink = _FigureSink(out_dir, pdf)
        for k, page in enumerate(verdict_figures(verdicts), 1):  # as many pages as the verdict takes
            sink.figure_page(page, "verdict" if k == 1 else f"verdict_{k}")
        contexts = []
        for c in comparisons:
            try:
                contexts.append(_case_context(c, sink, out_dir, interactive=live))
            except Exception as err:  # a case whose figures cannot be made is a note, not a stop
                plt.close("all")
                contexts.append({"name": c.case.name, "description": c.case.description, "failed":
                                 f"{type(err).__name__}: {err}", "probes": [], "runs": [], "case_figures": [],
                                 "probe_sections": [], "late_figures": [], "snapshot_figures": [], "notes": [],
                                 "validation": None, "studies": []})
        for c, why in broken:
            contexts.append({"name": c.name, "description": c.description, "failed": f"the comparison failed: {why}",
                             "probes": [], "runs": [], "case_figures": [], "probe_sections": [], "late_figures": [],
                             "snapshot_figures": [], "notes": [], "validation": None, "studies": []})
            global_notes.append(f"{c.name}: not compared ({why})")
        history_figs = []
        for c in cases:
            for metric in TRACKED:
                f = sink.guarded(lambda: figures.history_figure(history, c.name, metric, profile or "default"),
                                 f"{c.name}_history_{metric}", f"{c.name}: {metric} over the recorded commits "
                                                               f"({profile or 'default'} profile).", global_notes)
                if f:
                    history_figs.append(f)
    tmp_pdf.replace(pdf_path)
    atomic_write_json(out_dir / "pdf_pages.json", {"pdf": "report.pdf", "pages": sink.pages})

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True)
    html = env.get_template("report.html.j2").render(
        generated=_now(), version=__version__, commit=git_commit() or "unknown", cases=contexts, profile=profile,
        regressions=regressions, not_compared=not_compared, history_figures=history_figs,
        verification=_verification_context(verification), failed_runs=failed_runs or [], drift=drift,
        verdicts=verdicts, thresholds=THRESHOLD_TEXT, live=live, notes=global_notes,
        baselines=[str(b.baseline) for b in baseline_checks if b.baseline is not None])
    atomic_write_text(out_dir / "index.html", html)
    return ReportResult(out_dir, out_dir / "index.html", pdf_path, all_metrics, regressions)


def _verification_context(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The verification table: one row per check, one column per solver, and the checks' bounds."""
    checks = list(dict.fromkeys(r["check"] for r in rows))
    solvers = sorted(dict.fromkeys(r["solver"] for r in rows), key=report_rank)
    cell = {(r["check"], r["solver"]): r for r in rows}
    table = []
    for c in checks:
        first = next(r for r in rows if r["check"] == c)
        cells = []
        for s in solvers:
            r = cell.get((c, s))
            if r is None:
                cells.append({"text": "-", "cls": "na", "title": "not run"})
            elif r["passed"] is None:
                cells.append({"text": "n/a", "cls": "na", "title": r["note"]})
            elif r["value"] is None:
                cells.append({"text": "FAIL", "cls": "fail", "title": r["note"]})
            elif r.get("n_members"):  # an ensemble's verdict: the median and the members' range
                lo, hi = r["value_range"]
                verdict = row_verdict(r)
                cells.append({"text": f"{r['value']:.3g} {r['unit']} ({lo:.3g}-{hi:.3g}, {r['n_inside']}/{r['n_members']})",
                              "cls": {"pass": "pass", "fail": "fail"}.get(verdict, "warn"), "title": r["note"]})
            else:
                cells.append({"text": f"{r['value']:.3g} {r['unit']}", "cls": "pass" if r["passed"] else "fail",
                              "title": r["note"] or ("passed" if r["passed"] else "outside the bound")})
        table.append({"check": c, "title": first["title"], "quantity": first["quantity"], "bound": first["bound_text"],
                      "reason": first["reason"], "spacing": first["spacing_m"], "cells": cells})
    notes = [r for r in rows if r["note"] and r["passed"] is not None]
    return {"solvers": solvers, "rows": table, "notes": notes,
            "passed": sum(1 for r in rows if r["passed"]), "applicable": sum(1 for r in rows if r["passed"] is not None),
            "scatter": sum(1 for r in rows if row_verdict(r) == "scatter"),
            "members": VERIFICATION_MEMBERS, "undecided_factor": UNDECIDED_FACTOR}


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def metrics_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())
