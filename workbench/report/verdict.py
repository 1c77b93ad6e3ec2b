"""The verdict page: per case and solver, a few figures coloured against stated thresholds, and one
plain sentence per solver. It opens the HTML report and is the first page of the PDF (the first
pages, as many as it takes).

The figures pool every matched impact over the case's probes (against the experiment where the case
has one, else against the reference solver). The thresholds are a reading aid, not a pass mark: a
peak within 25 % of the reference is as close as single-phase solvers get on violent impacts (the
paper's own MPS and level set overshoot first peaks by more), and the run-to-run scatter of chaotic
impacts is tens of per cent (README, "The report").
"""

from __future__ import annotations

import math
import textwrap
from typing import Any

import numpy as np

#: (green up to, amber up to) of each figure; beyond amber is red. The peak ratio is judged by
#: max(ratio, 1 / ratio).
THRESHOLDS = {
    "peak_ratio": (1.25, 2.0),
    "timing_ms": (20.0, 50.0),
    "impulse_pct": (20.0, 50.0),
    "sg_c": (0.3, 0.6),
    "matched_share": (1.0, 0.5),  # green = all impacts matched, amber = at least half
}
THRESHOLD_TEXT = [
    "impacts matched: green all, amber at least half, red fewer",
    "mean peak ratio (solver / reference): green within 1/1.25 to 1.25, amber within 1/2 to 2, red beyond",
    "mean |timing error|: green <= 20 ms, amber <= 50 ms, red beyond",
    "mean |impulse error|: green <= 20 %, amber <= 50 %, red beyond",
    "Sprague-Geers comprehensive error C over the record: green <= 0.3, amber <= 0.6, red beyond",
    "verification checks: green every applicable check passed, amber the rest within the solver's own ensemble "
    "scatter, red otherwise",
]


def _grade(metric: str, value: float | None) -> str:
    if value is None or not np.isfinite(value):
        return "na"
    green, amber = THRESHOLDS[metric]
    if metric == "matched_share":
        return "pass" if value >= green else "warn" if value >= amber else "fail"
    if metric == "peak_ratio":
        value = max(value, 1.0 / value) if value > 0 else math.inf
    return "pass" if value <= green else "warn" if value <= amber else "fail"


def _mean(values) -> float | None:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else None


def solver_figures(cmp, solver: str) -> dict[str, Any]:
    """The pooled figures of one solver over the probes of one comparison."""
    frames = [pc.impacts[solver] for pc in cmp.probes if solver in pc.impacts]
    summaries = [pc.summary[solver] for pc in cmp.probes if solver in pc.summary]
    n_impacts = sum(len(df) for df in frames)
    matched = [df[df["p"].notna()] for df in frames]
    n_matched = sum(len(df) for df in matched)

    def pooled(column, absolute=False):
        vals = [x for df in matched for x in (df[column].abs() if absolute else df[column]).tolist()]
        return _mean(vals)

    logs = [abs(math.log(x)) for df in matched for x in df["peak_ratio"].tolist() if x and x > 0 and np.isfinite(x)]
    return {"n_impacts": n_impacts, "n_matched": n_matched, "mean_abs_log_ratio": _mean(logs),
            "matched_share": n_matched / n_impacts if n_impacts else None,
            "peak_ratio": pooled("peak_ratio"), "timing_ms": pooled("timing_error_ms", True),
            "timing_signed_ms": pooled("timing_error_ms"),
            "impulse_pct": pooled("impulse_error_pct", True), "impulse_ratio": pooled("impulse_ratio"),
            "sg_c": _mean(s.get("sg_c") for s in summaries)}


def _verification(rows: list[dict[str, Any]], solver: str) -> tuple[int, int, int]:
    """(passed, applicable, within the ensemble's scatter) of one solver's verification checks."""
    mine = [r for r in rows if r["solver"] == solver and r["passed"] is not None]
    return (sum(1 for r in mine if r["passed"]), len(mine),
            sum(1 for r in mine if r.get("verdict") == "scatter"))


def _sentence(solver: str, f: dict[str, Any], reference: str, checks: tuple[int, int],
              validation: list[dict[str, Any]]) -> str:
    if not f["n_impacts"]:
        return f"{solver}: no reference impact to compare with."
    parts = [f"{f['n_matched']} of {f['n_impacts']} impacts matched"]
    if f["peak_ratio"] is not None:
        r = f["peak_ratio"]
        lag = f["timing_signed_ms"]
        when = ("" if lag is None else " (on time on average)" if abs(lag) < 0.5
                else f" ({'late' if lag > 0 else 'early'} by {abs(lag):.0f} ms on average)")
        parts.append(f"peaks {r:.2f} times the {reference}'s on average{when}")
    if f["impulse_pct"] is not None:
        parts.append(f"impulse off by {f['impulse_pct']:.0f} % (ratio {f['impulse_ratio']:.2f})")
    if f["sg_c"] is not None:
        parts.append(f"Sprague-Geers C {f['sg_c']:.2f}")
    passed, applicable, scatter = checks
    if applicable:
        parts.append(f"{passed} of {applicable} verification checks passed"
                     + (f" ({scatter} more within the solver's own scatter)" if scatter else ""))
    mine = [r for r in validation if r["solver"] == solver]
    if mine:
        outside = [r for r in mine if r["verdict"] == "outside"]
        unknown = [r for r in mine if r["verdict"] == "unknown"]
        within = [r for r in mine if r["verdict"] == "within"]
        text = f"{len(outside)} of {len(mine)} peak and impulse differences exceed the validation uncertainty"
        if within:
            text += f", {len(within)} lie within it"
        if unknown:
            partial = sum(1 for r in unknown if r.get("u_run") is not None and r.get("u_grid") is None)
            text += (f", {len(unknown)} cannot be judged ("
                     + (f"{partial} with only the ensemble's part of u_num, no grid study; " if partial else "")
                     + "no usable u_num or u_D otherwise)" if partial < len(unknown) else
                     f", {len(unknown)} cannot be judged (only the ensemble's part of u_num: no grid study)")
        parts.append(text)
    return f"{solver}: " + "; ".join(parts) + "."


def register_verdict(cmp) -> dict[str, Any] | None:
    """The part of the verdict that leads where the experiment has a register (repeated experiments):
    per solver, its impacts inside the register's central 95 % band out of impacts scored, each
    impact's percentile, and its ensemble's spread; None without a register."""
    from workbench.compare.register_scores import band_count

    probes = [pc for pc in cmp.probes if pc.register is not None and pc.register_rows]
    if not probes:
        return None
    rows, sentences = [], []
    impacts = [(pc.probe, k) for pc in probes for k in pc.register.impacts]
    solvers = list(dict.fromkeys(s for pc in probes for s in pc.register_rows))
    for s in solvers:
        mine = [r for pc in probes for r in pc.register_rows.get(s, [])]
        inside, scored = band_count(mine)
        cells = []
        for probe, k in impacts:
            r = next((x for x in mine if x["probe"] == probe and x["impact"] == k), None)
            if r is None or r.get("percentile") is None:
                cells.append({"text": "-", "cls": "na", "title": (r or {}).get("note", "not scored")})
                continue
            members = r.get("members")
            spread = ""
            if members and members["spread"].get("n", 0) > 1:
                sp = members["spread"]
                spread = f"{sp['n']} members {sp['min'] / 1e3:.1f}-{sp['max'] / 1e3:.1f} kPa"
            cells.append({"text": f"P{r['percentile']:.0f}", "members": spread,
                          "cls": "pass" if r["inside_band"] else "fail",
                          "title": f"peak {r['peak']:.0f} Pa; band {r['register']['band_lo']:.0f}-"
                                   f"{r['register']['band_hi']:.0f} Pa; {r['iqr_distance']:+.2f} IQR from the median"})
        grade = "na" if not scored else "pass" if inside == scored else "warn" if inside >= scored / 2 else "fail"
        rows.append({"solver": s, "band": {"text": f"{inside}/{scored}", "cls": grade}, "cells": cells})
        if scored:
            pcts = ", ".join(f"{r['percentile']:.0f}" for r in mine if r.get("percentile") is not None)
            sentence = (f"{s}: {inside} of {scored} impact peaks inside the central 95 % of the repeated experiments "
                        f"(percentiles {pcts})")
            spreads = [r["members"]["spread"] for r in mine if r.get("members")]
            if spreads:
                rel = [sp.get("relative_spread") for sp in spreads if sp.get("relative_spread") is not None]
                sentence += (f"; its {spreads[0]['n']}-member ensemble spreads by "
                             + ", ".join(f"{100 * x:.0f}" for x in rel) + " % of its median (max - min) per impact")
            sentences.append(sentence + ".")
        else:
            sentences.append(f"{s}: no impact could be scored against the register (no matched impact).")
    reg = probes[0].register
    return {"columns": [f"{probe} impact {k}" for probe, k in impacts], "rows": rows, "sentences": sentences,
            "what": f"{reg.n_repetitions} repeated experiments ({reg.name}"
                    + (f" and {len(probes) - 1} more register(s)" if len(probes) > 1 else "") + ")"}


def case_verdict(cmp, verification: list[dict[str, Any]]) -> dict[str, Any]:
    """The verdict table and sentences of one case."""
    solvers = list(dict.fromkeys(s for pc in cmp.probes for s in pc.impacts))
    ref_kinds = {pc.reference_kind for pc in cmp.probes if pc.reference is not None}
    if "experiment" in ref_kinds:
        reference = "experiment"
    elif ref_kinds:
        reference = "reference solver " + ", ".join(sorted(k.split(":", 1)[1] for k in ref_kinds))
    else:
        reference = "nothing (no runs)"
    short_ref = "experiment" if reference == "experiment" else reference.replace("reference solver ", "")
    rows, sentences, figs = [], [], {}
    for s in solvers:
        f = solver_figures(cmp, s)
        figs[s] = f
        checks = _verification(verification, s)
        ver_grade = ("na" if not checks[1] else "pass" if checks[0] == checks[1]
                     else "warn" if checks[0] + checks[2] == checks[1] else "fail")
        rows.append({"solver": s, "cells": [
            {"text": f"{f['n_matched']}/{f['n_impacts']}", "cls": _grade("matched_share", f["matched_share"])},
            {"text": _num(f["peak_ratio"], 3), "cls": _grade("peak_ratio", f["peak_ratio"])},
            {"text": _num(f["timing_ms"], 3), "cls": _grade("timing_ms", f["timing_ms"])},
            {"text": _num(f["impulse_pct"], 3), "cls": _grade("impulse_pct", f["impulse_pct"])},
            {"text": _num(f["sg_c"], 2), "cls": _grade("sg_c", f["sg_c"])},
            {"text": (f"{checks[0]}/{checks[1]}" + (f" (+{checks[2]} in scatter)" if checks[2] else "")) if checks[1]
             else "-", "cls": ver_grade},
        ]})
        sentences.append(_sentence(s, f, short_ref, checks, cmp.validation))
    closest = _closest(figs)
    return {"case": cmp.case.name, "reference": reference, "rows": rows, "sentences": sentences,
            "closest": closest.replace("REF", short_ref) if closest else "", "register": register_verdict(cmp)}


#: a solver is ranked as "closest" only when it matched at least this share of the reference impacts
CLOSEST_MIN_MATCHED = 0.5


def _closest(figs: dict[str, dict[str, Any]]) -> str:
    """The solver closest to the reference in peaks (mean |ln(peak ratio)| over the impacts, so that
    a peak twice too high and one half too high count alike) and in impulse, among the solvers that
    matched at least half of the impacts."""
    ranked = {s: f for s, f in figs.items() if (f["matched_share"] or 0) >= CLOSEST_MIN_MATCHED}
    by_peak = {s: f["mean_abs_log_ratio"] for s, f in ranked.items() if f["mean_abs_log_ratio"] is not None}
    by_impulse = {s: f["impulse_pct"] for s, f in ranked.items() if f["impulse_pct"] is not None}
    parts = []
    if by_peak:
        best = min(by_peak, key=by_peak.get)
        parts.append(f"closest to the REF in peak pressure: {best} (typical factor "
                     f"{math.exp(figs[best]['mean_abs_log_ratio']):.2f} off, mean ratio {figs[best]['peak_ratio']:.2f})")
    if by_impulse:
        best = min(by_impulse, key=by_impulse.get)
        parts.append(f"in impulse: {best} ({figs[best]['impulse_pct']:.0f} % off)")
    if parts:
        parts[-1] += f" (among solvers matching at least {100 * CLOSEST_MIN_MATCHED:.0f} % of the impacts)"
    text = "; ".join(parts) + "."
    return text[0].upper() + text[1:] if parts else ""


def _num(v, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


#: the PDF's verdict pages: A4, the body between these heights (figure fractions)
PAGE_SIZE = (8.27, 11.69)
PAGE_TOP, PAGE_BOTTOM = 0.97, 0.04
VERDICT_TITLE = "Verdict: how close each solver is to the reference"
_COLOURS = {"pass": "#d8f0d8", "warn": "#fbe9c0", "fail": "#f6c9c9", "na": "#f2f2f2"}
_COLUMNS = ["solver", "impacts matched", "mean peak ratio", "mean |timing| ms", "mean |impulse err| %", "SG C",
            "verification"]
_ROW = 0.018  # the height of one table row
_LINE = 0.0105  # the height of one line of a sentence


class _Pages:
    """The verdict laid out from the top down on as many A4 pages as it needs: a block that does not
    fit below the last one starts a new page, headed "continued", and the heading of the section it
    breaks is repeated there, "(continued)"; a table that does not fit goes on over the next page
    under its column labels again."""

    def __init__(self):
        self.figures = []
        self.section = None  # the heading of the section being drawn
        self._new_page()

    def _new_page(self):
        import matplotlib.pyplot as plt

        self.fig = plt.figure(figsize=PAGE_SIZE)
        self.figures.append(self.fig)
        first = len(self.figures) == 1
        self.fig.text(0.05, PAGE_TOP, VERDICT_TITLE + ("" if first else " (continued)"), fontsize=13 if first else 11,
                      weight="bold", va="top")
        self.y = PAGE_TOP - 0.03
        self.fresh = True  # nothing below the header yet: a block taller than a page is drawn anyway
        if self.section:
            self._heading(self.section + " (continued)")

    def _room(self, height: float) -> None:
        """Start a new page unless ``height`` fits below what is drawn."""
        if self.y - height < PAGE_BOTTOM and not self.fresh:
            self._new_page()

    def _heading(self, text: str) -> None:
        self.fig.text(0.05, self.y, text, fontsize=9, weight="bold", va="top")
        self.y -= 0.013

    def heading(self, text: str, keep: float) -> None:
        """A section's heading, on a new page unless ``keep`` more fits below it (a heading is not
        left alone at the foot of a page)."""
        self.section = None
        self._room(0.013 + keep)
        self._heading(text)
        self.section = text
        self.fresh = False

    def text(self, text: str, height: float, x: float = 0.06, **style) -> None:
        self._room(height)
        self.fig.text(x, self.y, text, va="top", **style)
        self.y -= height
        self.fresh = False

    def sentences(self, sentences: list[str]) -> None:
        for sentence in sentences:
            text = textwrap.fill(sentence, 140, subsequent_indent="    ")
            self.text(text, _LINE * (text.count("\n") + 1) + 0.003, fontsize=6)

    def table(self, labels, cells, colours, row: float, fontsize: float) -> None:
        """The rows ``cells`` under ``labels``, as many on a page as fit (at least two, or the last one)."""
        while cells:
            fits = int((self.y - PAGE_BOTTOM) / row + 1e-9) - 1  # the rows below the column labels
            if fits < min(2, len(cells)) and not self.fresh:
                self._new_page()
                continue
            n = max(1, min(fits, len(cells)))
            height = row * (n + 1)
            ax = self.fig.add_axes([0.05, self.y - height, 0.9, height])
            ax.axis("off")
            table = ax.table(cellText=cells[:n], colLabels=labels, cellColours=colours[:n], loc="upper left",
                             cellLoc="center", bbox=[0, 0, 1, 1])
            table.auto_set_font_size(False)
            table.set_fontsize(fontsize)
            self.y -= height + 0.008
            self.fresh = False
            cells, colours = cells[n:], colours[n:]

    def gap(self, height: float) -> None:
        self.y -= height


def verdict_figures(verdicts: list[dict[str, Any]]) -> list:
    """The verdict pages of the PDF: the coloured tables and the sentences, on as many A4 pages as
    they take, each page after the first headed "continued" and every page numbered when there are
    several (the HTML shows the same verdict on one page)."""
    pages = _Pages()
    legend = textwrap.fill("Colours: " + "; ".join(THRESHOLD_TEXT) + ". A reading aid, not a pass mark. "
                           "Against a register of repeated experiments: P = the percentile of the solver's own largest "
                           "pressure among the repetitions, green inside their central 95 % (2.5-97.5 %), red outside. "
                           "Every figure is in metrics.json.", 150)
    pages.text(legend, 0.012 * (legend.count("\n") + 1) + 0.02, fontsize=6, x=0.05)
    for v in verdicts:
        reg = v.get("register")
        if reg is not None and reg["rows"]:
            two_lines = any(c.get("members") for r in reg["rows"] for c in r["cells"])
            row = _ROW * (1.7 if two_lines else 1.0)
            heading = f"{v['case']}: against the experiment's own scatter, {reg['what']}"
            pages.heading(heading, keep=row * (1 + min(2, len(reg["rows"]))))
            cells = [[r["solver"], r["band"]["text"]] + [c["text"] + (f"\n{c['members']}" if c.get("members") else "")
                                                         for c in r["cells"]] for r in reg["rows"]]
            colours = [["white", _COLOURS[r["band"]["cls"]]] + [_COLOURS[c["cls"]] for c in r["cells"]]
                       for r in reg["rows"]]
            pages.table(["solver", "inside 95 % band"] + reg["columns"], cells, colours, row, 6)
            pages.sentences(reg["sentences"])
            pages.gap(0.008)
        heading = (f"{v['case']} against the single packaged record (timing, impulse, SG: only a time series has them)"
                   if reg is not None else f"{v['case']} (against {v['reference']})")
        if v["rows"]:
            pages.heading(heading, keep=_ROW * (1 + min(2, len(v["rows"]))))
            cells = [[r["solver"]] + [c["text"] for c in r["cells"]] for r in v["rows"]]
            colours = [["white"] + [_COLOURS[c["cls"]] for c in r["cells"]] for r in v["rows"]]
            pages.table(_COLUMNS, cells, colours, _ROW, 6.5)
        else:
            pages.heading(heading, keep=_LINE)
            pages.text("No solver run to compare.", _LINE + 0.003, fontsize=6)
        pages.sentences(v["sentences"] + ([v["closest"]] if v["closest"] else []))
        pages.gap(0.012)
    n = len(pages.figures)
    if n > 1:
        for k, fig in enumerate(pages.figures, 1):
            fig.text(0.95, PAGE_TOP, f"page {k} of {n}", fontsize=7, ha="right", va="top", color="0.3")
    return pages.figures
