"""Report figures. Each function draws one figure from a comparison (never from solver internals)
and returns the matplotlib Figure; the builder saves it as PNG for the HTML and as a PDF page."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from workbench.compare.case_compare import CaseComparison, ProbeComparison  # noqa: E402
from workbench.model.motion import TankMotion  # noqa: E402
from workbench.rundir.snapshots import field_path, read_field, read_surface, surface_files, surface_stem  # noqa: E402
from workbench.solvers.registry import colour_of  # noqa: E402



class NothingToShow(Exception):
    """A figure with nothing to draw: the report shows the reason as a one-line note instead."""


def _colour(label: str) -> str:
    return colour_of(label)[0]


def _style(label: str) -> str:
    return colour_of(label)[1]


def _probe_title(case_name: str, pc: ProbeComparison) -> str:
    flag = " (ASSUMED position)" if pc.assumed else ""
    return f"{case_name} - {pc.probe}{flag}"


#: solvers that are a linear theory: their line is faded where it departs from the reference
THEORY_SOLVERS = ("linear",)
#: linear theory is faded from where its running RMS difference from the reference, over one
#: dominant period, exceeds this share of the reference's range
THEORY_DEPARTURE = 0.25
#: a panel's shared pressure axis stops at this multiple of the reference's largest value
#: (a solver's spikes above it are named in the panel)
Y_CAP_OVER_REFERENCE = 2.5


def theory_departure_time(pc: ProbeComparison, label: str) -> float | None:
    """When a linear-theory signal first departs from the reference by more than THEORY_DEPARTURE of
    the reference's range (running RMS over one dominant period), or None."""
    from workbench.signals.measures import resample
    from workbench.signals.peaks import dominant_period

    ref, sig = pc.reference, pc.signals.get(label)
    if ref is None or sig is None or len(ref.t) < 8 or pc.reference_kind == f"solver:{label}":
        return None
    period = dominant_period(ref.t, ref.mid) or 0.1 * (ref.t[-1] - ref.t[0])
    grid = np.arange(max(ref.t[0], sig.t[0]), min(ref.t[-1], sig.t[-1]), period / 50)
    if len(grid) < 60:
        return None
    a = resample(ref.t, ref.mid, grid)
    b = resample(sig.t, sig.p, grid)
    d2 = pd.Series((a - b) ** 2).rolling(50, min_periods=50).mean().to_numpy()
    scale = float(np.nanmax(a) - np.nanmin(a)) or 1.0
    over = np.flatnonzero(np.sqrt(d2) > THEORY_DEPARTURE * scale)
    return float(grid[over[0]] - period) if over.size else None


def _draw_reference(ax, pc: ProbeComparison, t0: float | None = None, t1: float | None = None) -> None:
    ref = pc.reference
    if ref is None:
        return
    sel = slice(None) if t0 is None else (ref.t >= t0) & (ref.t <= t1)
    if ref.kind == "envelope":
        ax.fill_between(ref.t[sel], ref.p_min[sel], ref.p[sel], color="0.55", lw=0, alpha=0.8,
                        label="experiment (min-max envelope)", zorder=1)
    elif ref.label == "experiment":
        ax.plot(ref.t[sel], ref.p[sel], color="black", lw=0.8, label="experiment", zorder=4)
    else:  # a solver as the reference: drawn over the panel's solver, thin, so that neither hides the other
        ax.plot(ref.t[sel], ref.p[sel], color="black", lw=0.7, label=f"{ref.label} (reference)", zorder=4)


def _draw_solver(ax, pc: ProbeComparison, label: str, t0: float | None = None, t1: float | None = None,
                 lw: float = 0.8) -> str:
    """One solver's line (faded after a linear theory departs); returns a note for the panel."""
    sig = pc.signals[label]
    sel = slice(None) if t0 is None else (sig.t >= t0) & (sig.t <= t1)
    t, p = sig.t[sel], sig.p[sel]
    note = ""
    if label in THEORY_SOLVERS:
        lw = max(lw, 1.2)
    depart = theory_departure_time(pc, label) if label in THEORY_SOLVERS else None
    if depart is not None and len(t) and depart < t[-1]:
        before = t <= depart
        ax.plot(t[before], p[before], color=_colour(label), ls=_style(label), lw=lw, label=label, zorder=3)
        ax.plot(t[~before], p[~before], color=_colour(label), ls=_style(label), lw=lw, alpha=0.25, zorder=3,
                label=f"{label} (faded: outside linear theory)")
        note = (f"linear theory faded after t = {depart:.2f} s (RMS departure > {100 * THEORY_DEPARTURE:.0f} % "
                "of the reference range)")
    else:
        # over an envelope the line is a little transparent, so the grey band shows through
        see_through = pc.reference is not None and pc.reference.kind == "envelope"
        ax.plot(t, p, color=_colour(label), ls=_style(label), lw=lw, label=label, alpha=0.7 if see_through else 0.95,
                zorder=3)
    return note


def _mark_impacts(ax, pc: ProbeComparison, t0: float | None = None, t1: float | None = None,
                  numbers: bool = True) -> None:
    if pc.reference_impacts is None:
        return
    for r in pc.reference_impacts.itertuples():
        if t0 is None or t0 <= r.t <= t1:
            ax.axvline(r.t, color="k", lw=0.5, ls="--", alpha=0.45, zorder=2)
            if numbers:
                ax.annotate(f"{int(r.impact)}", (r.t, 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                            ha="center", va="bottom", color="0.3")


def _shared_ylim(pc: ProbeComparison, labels: list[str], t0=None, t1=None) -> tuple[float, float, float]:
    """(low, high, cap) of a shared pressure axis: every series, capped at a multiple of the reference."""
    lo, hi = [], []
    for sig in [pc.reference] + [pc.signals[k] for k in labels]:
        if sig is None or not len(sig.t):
            continue
        sel = slice(None) if t0 is None else (sig.t >= t0) & (sig.t <= t1)
        lo.append(float(np.min((sig.p_min if sig.p_min is not None else sig.p)[sel], initial=0.0)))
        hi.append(float(np.max(sig.p[sel], initial=0.0)))
    ref_max = float(np.max(pc.reference.p)) if pc.reference is not None and len(pc.reference.p) else max(hi or [1])
    cap = Y_CAP_OVER_REFERENCE * max(ref_max, 1e-9)
    top = min(max(hi or [1.0]), cap)
    bottom = max(min(lo or [0.0]), -0.5 * cap)
    pad = 0.05 * (top - bottom or 1.0)
    return bottom - pad, top + pad, cap


def _panel_solvers(pc: ProbeComparison) -> list[str]:
    return [k for k in pc.signals if pc.reference_kind != f"solver:{k}"]


def pressure_panels(cmp: CaseComparison, pc: ProbeComparison) -> plt.Figure | None:
    """Small multiples (the paper's Figs. 3 and 5): one panel per solver, the reference in every
    panel, shared axes, the reference impacts marked and numbered."""
    labels = _panel_solvers(pc)
    if not labels:
        return None
    n = len(labels)
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.55 * n + 0.9), dpi=110, sharex=True, sharey=True, squeeze=False)
    low, high, cap = _shared_ylim(pc, labels)
    for ax, label in zip(axes[:, 0], labels):
        _draw_reference(ax, pc)
        note = _draw_solver(ax, pc, label)
        _mark_impacts(ax, pc, numbers=ax is axes[0, 0])
        top = float(np.max(pc.signals[label].p)) if len(pc.signals[label].p) else 0.0
        if top > high:
            note = (note + "; " if note else "") + f"peaks up to {top / 1000:.3g} kPa, above the shared axis"
        ax.text(0.005, 0.96, label, transform=ax.transAxes, fontsize=8, va="top", color=_colour(label),
                fontweight="bold", bbox=dict(facecolor="white", edgecolor="none", alpha=0.7, pad=1))
        if note:
            ax.text(0.995, 0.96, note, transform=ax.transAxes, fontsize=6, va="top", ha="right", color="0.25",
                    bbox=dict(facecolor="white", edgecolor="none", alpha=0.7, pad=1))
        ax.set_ylim(low, high)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.set_ylabel("p (Pa)", fontsize=7)
    axes[-1, 0].set_xlabel("t (s)")
    ref = ("experiment" if pc.reference_kind == "experiment"
           else pc.reference_kind.replace("solver:", "reference solver "))
    fig.suptitle(f"{_probe_title(cmp.case.name, pc)}: gauge pressure, one panel per solver; grey/black = {ref}; "
                 "dashed = reference impacts", fontsize=9)
    fig.tight_layout(h_pad=0.2)
    return fig


def impact_zoom(cmp: CaseComparison, pc: ProbeComparison, half_width: float = 0.3) -> plt.Figure | None:
    """Every solver over the largest reference impact, +-half_width (the paper's Fig. 7 view)."""
    if pc.reference_impacts is None or pc.reference_impacts.empty:
        return None
    r = pc.reference_impacts.loc[pc.reference_impacts["p"].idxmax()]
    t0, t1 = r.t - half_width, r.t + half_width
    fig, ax = plt.subplots(figsize=(9.5, 3.8), dpi=110)
    _draw_reference(ax, pc, t0, t1)
    labels = _panel_solvers(pc)
    left_out = ""
    if all(k in labels for k in SCHEME_PAIR):  # the traditional MPS has its own overlay (Fig. 2)
        labels = [k for k in labels if k != SCHEME_PAIR[0]]
        left_out = f" ({SCHEME_PAIR[0]}: see the Fig. 2 overlay)"
    for label in labels:
        _draw_solver(ax, pc, label, t0, t1, lw=1.1)
    _mark_impacts(ax, pc, t0, t1, numbers=False)
    low, high, cap = _shared_ylim(pc, labels, t0, t1)
    ax.set_ylim(low, high)
    ax.set_xlim(t0, t1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("gauge pressure (Pa)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{_probe_title(cmp.case.name, pc)}: impact {int(r.impact)} at t = {r.t:.3f} s{left_out}",
                 fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    fig.tight_layout()
    return fig


#: the paper's Fig. 2 pair: the traditional against the present MPS
SCHEME_PAIR = ("mps-traditional", "mps")


def scheme_overlay(cmp: CaseComparison, pc: ProbeComparison) -> plt.Figure | None:
    """Traditional against present MPS with the reference (the paper's Fig. 2)."""
    if not all(k in pc.signals for k in SCHEME_PAIR):
        return None
    fig, ax = plt.subplots(figsize=(10, 3.2), dpi=110)
    _draw_reference(ax, pc)
    for label, lw in zip(SCHEME_PAIR, (0.7, 1.0)):
        _draw_solver(ax, pc, label, lw=lw)
    _mark_impacts(ax, pc)
    low, high, cap = _shared_ylim(pc, list(SCHEME_PAIR))
    ax.set_ylim(low, high)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("gauge pressure (Pa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", ncol=3)
    ax.set_title(f"{_probe_title(cmp.case.name, pc)}: traditional against present MPS (paper's Fig. 2)", fontsize=10)
    fig.tight_layout()
    return fig


def impact_errors(cmp: CaseComparison, pc: ProbeComparison) -> plt.Figure | None:
    """Per reference impact: peak ratio, impulse ratio and timing error of each solver."""
    from matplotlib.ticker import MaxNLocator

    if not pc.impacts:
        return None
    if not any(len(df) for df in pc.impacts.values()):
        raise NothingToShow("no impacts were detected in the reference, so there is no per-impact figure")
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2), dpi=110)
    labels = list(pc.impacts)
    width = 0.8 / max(len(labels), 1)
    for k, label in enumerate(labels):
        df = pc.impacts[label]
        x = df["impact"].to_numpy() + (k - (len(labels) - 1) / 2) * width
        for ax, column in zip(axes, ("peak_ratio", "impulse_ratio", "timing_error_ms")):
            ax.bar(x, df[column], width, color=_colour(label), label=label)
    ref = "experiment" if pc.reference_kind == "experiment" else pc.reference_kind.replace("solver:", "")
    for ax, level, name in zip(axes, (1.0, 1.0, 0.0), (f"peak / {ref} peak", f"impulse / {ref} impulse",
                                                       f"t_peak - t_{ref} (ms)")):
        ax.axhline(level, color="k", lw=0.8)
        ax.set_ylabel(name, fontsize=8)
        ax.set_xlabel("impact")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3, axis="y")
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{_probe_title(cmp.case.name, pc)}: per impact against {ref} (1 = exact; timing positive = late)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def register_figure(cmp: CaseComparison, pc: ProbeComparison) -> plt.Figure | None:
    """Per register impact: the repeated experiments' peaks (box: quartiles, whiskers: the central 95 %,
    dots: every repetition), the packaged single record's peak, each solver's own largest pressure and
    its ensemble members."""
    reg = pc.register
    if reg is None:
        return None
    labels = [label for label in pc.register_rows if any(r.get("peak") is not None for r in pc.register_rows[label])]
    impacts = reg.impacts
    fig, ax = plt.subplots(figsize=(10, 4.6), dpi=110)
    rng = np.random.default_rng(0)  # the strip's jitter only
    for k in impacts:
        v = reg.values_of(k)
        lo, q1, med, q3, hi = np.percentile(v, [2.5, 25, 50, 75, 97.5])
        ax.add_patch(plt.Rectangle((k - 0.18, q1), 0.36, q3 - q1, facecolor="0.88", edgecolor="0.4", lw=0.8, zorder=1))
        ax.plot([k - 0.18, k + 0.18], [med, med], color="0.2", lw=1.4, zorder=2)
        ax.plot([k, k], [lo, q1], color="0.4", lw=0.8, zorder=1)
        ax.plot([k, k], [q3, hi], color="0.4", lw=0.8, zorder=1)
        for y in (lo, hi):
            ax.plot([k - 0.08, k + 0.08], [y, y], color="0.4", lw=0.8, zorder=1)
        ax.scatter(k - 0.3 + 0.1 * rng.uniform(-1, 1, len(v)), v, s=5, color="0.55", alpha=0.6, zorder=2, lw=0)
    if pc.reference_kind == "experiment" and pc.reference_impacts is not None:
        single = pc.reference_impacts
        ax.scatter(single["impact"], single["p"], marker="x", color="k", s=30, zorder=4,
                   label="the packaged single record")
    width = 0.36 / max(len(labels), 1)
    for j, label in enumerate(labels):
        dx = 0.22 + j * width
        rows = [r for r in pc.register_rows[label] if r.get("peak") is not None]
        ax.scatter([r["impact"] + dx for r in rows], [r["peak"] for r in rows], marker="D", s=28,
                   color=_colour(label), edgecolor="k", lw=0.5, zorder=5, label=label)
        for r in pc.register_rows[label]:
            peaks = [x for x in (r.get("members") or {}).get("peaks", []) if x is not None]
            if peaks:
                ax.scatter(np.full(len(peaks), r["impact"] + dx), peaks, marker="_", s=60, color=_colour(label),
                           lw=1.2, zorder=4)
    ax.set_xticks(impacts)
    ax.set_xlim(0.4, max(impacts) + 0.5 + 0.36)
    ax.set_xlabel("impact")
    ax.set_ylabel("peak pressure (Pa)")
    ax.grid(alpha=0.3, axis="y")
    members = any((r.get("members") or {}).get("peaks") for rows in pc.register_rows.values() for r in rows)
    if members:
        ax.scatter([], [], marker="_", s=60, color="0.3", lw=1.2, label="ensemble members (solver's colour)")
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{_probe_title(cmp.case.name, pc)}: impact peaks against {reg.n_repetitions} repeated experiments\n"
                 "box: quartiles and median; whiskers: central 95 % (2.5-97.5 %); grey dots: every repetition; "
                 "diamonds: each solver's own largest pressure", fontsize=8.5)
    fig.tight_layout()
    return fig


def free_surfaces(cmp: CaseComparison, t: float) -> plt.Figure | None:
    """Free surface from every run that wrote one at snapshot time t (tank frame)."""
    curves = []
    for label, rec in cmp.runs.items():
        for f in surface_files(rec.path / "snapshots"):
            ts, lines = read_surface(f)
            if np.isfinite(ts) and abs(ts - t) < 1e-6:
                curves.append((label, lines))
    if not curves:
        return None
    L, H = cmp.case.tank.length, cmp.case.tank.height
    fig, ax = plt.subplots(figsize=(8, 8 * H / L * 0.9 + 0.6), dpi=110)
    ax.plot([0, L, L, 0, 0], [0, 0, H, H, 0], color="k", lw=1)
    for label, lines in curves:
        for k, line in enumerate(lines):
            ax.plot(line[:, 0], line[:, 1], color=_colour(label), ls=_style(label), lw=1,
                    label=label if k == 0 else None)
    for p in cmp.case.probes:
        ax.plot(p.x, p.y, marker="s", color="k", ms=4)
        ax.annotate(p.name + ("*" if p.assumed else ""), (p.x, p.y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlim(-0.02 * L, 1.02 * L)
    ax.set_ylim(-0.02 * H, 1.02 * H)
    ax.set_title(f"{cmp.case.name}: free surface at t = {t:g} s (tank frame; * = assumed probe)", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def motion_history(cmp: CaseComparison) -> plt.Figure:
    case = cmp.case
    m = TankMotion.from_case(case)
    t = np.linspace(0, case.run.end_time, 4001)
    k = m.kinematics(t)
    fig, ax = plt.subplots(figsize=(10, 2.4), dpi=110)
    if m.rotates:
        ax.plot(t, np.degrees(k.angle), color="k", lw=1)
        ax.set_ylabel("roll angle (deg)")
    else:
        ax.plot(t, k.displacement[:, 0], color="k", lw=1, label="x")
        if np.any(k.displacement[:, 1]):
            ax.plot(t, k.displacement[:, 1], color="k", ls="--", lw=1, label="y")
        ax.set_ylabel("displacement (m)")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{case.name}: prescribed motion - {m.describe()}", fontsize=9)
    fig.tight_layout()
    return fig


def conservation(cmp: CaseComparison) -> plt.Figure | None:
    """Relative change of the water area from the runs that record it (RunRecord.water_amount_change)."""
    series = []
    for label, rec in cmp.runs.items():
        change = rec.water_amount_change()
        if change is not None:
            series.append((label, change[0], 100 * change[1]))
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(10, 2.6), dpi=110)
    for label, t, rel in series:
        ax.plot(t, rel, color=_colour(label), lw=1, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("water area change (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{cmp.case.name}: water conservation", fontsize=10)
    fig.tight_layout()
    return fig


def history_figure(history: pd.DataFrame, case: str, metric: str, profile: str = "default") -> plt.Figure | None:
    """A tracked metric over the recorded commits, for one profile (quick and default figures are not
    comparable)."""
    sel = history[(history["case"] == case) & (history["metric"] == metric) & (history["profile"] == profile)]
    if sel.empty or sel["git_commit"].nunique() < 2:
        return None
    commits = list(dict.fromkeys(sel.sort_values("recorded")["git_commit"]))
    fig, ax = plt.subplots(figsize=(8, 2.8), dpi=110)
    for (solver, probe), g in sel.groupby(["solver", "probe"]):
        x = [commits.index(c) for c in g["git_commit"]]
        ax.plot(x, g["value"], marker="o", ms=3, lw=0.8, color=_colour(solver), label=f"{solver} {probe}")
    ax.set_xticks(range(len(commits)))
    ax.set_xticklabels([c[:7] for c in commits], rotation=45, fontsize=7)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=3)
    ax.set_title(f"{case}: {metric} over commits", fontsize=10)
    fig.tight_layout()
    return fig


def convergence_figure(doc: dict, max_panels: int = 12) -> plt.Figure | None:
    """A grid convergence study: each output against the grid spacing, with the Richardson
    extrapolate at h = 0 and the fine grid's GCI band where the convergence is monotonic."""
    qs = [q for q in doc.get("quantities", []) if any(v is not None for v in q["values"])][:max_panels]
    if not qs:
        return None
    ncol = 3 if len(qs) >= 3 else len(qs)
    nrow = int(np.ceil(len(qs) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.5 * nrow + 0.6), dpi=110, squeeze=False)
    colour = _colour(doc.get("solver", ""))
    for ax, q in zip(axes.flat, qs):
        h = 1000 * np.asarray(q["spacings"], dtype=float)
        v = np.array([np.nan if x is None else x for x in q["values"]], dtype=float)
        ax.plot(h, v, "o-", color=colour, ms=4, lw=1)
        ext = q.get("extrapolated")
        if ext is not None and q.get("order") is not None:
            ax.plot([0.0], [ext], marker="*", color="k", ms=9, ls="none", label="extrapolate")
            ax.plot([0.0, h[0]], [ext, v[0]], color="k", ls=":", lw=0.8)
            if q.get("gci_fine21") is not None:
                band = q["gci_fine21"] * abs(v[0])
                ax.errorbar([h[0]], [v[0]], yerr=[band], color="k", capsize=3, lw=0.8)
        label = q["kind"] + (f", p = {q['order']:.2f}" if q.get("order") is not None else "")
        if q.get("gci_fine21") is not None and q.get("order") is not None:
            label += f", GCI {100 * q['gci_fine21']:.2g} %"
        ax.set_title(f"{q['quantity']}\n{label}", fontsize=7)
        ax.set_xlim(left=-0.05 * h.max(), right=1.08 * h.max())
        ax.set_xlabel("grid spacing h (mm)", fontsize=7)
        ax.set_ylabel(q["unit"], fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(qs):]:
        ax.set_visible(False)
    more = len([q for q in doc.get("quantities", []) if any(v is not None for v in q["values"])]) - len(qs)
    fig.suptitle(f"{doc['case']} / {doc['solver']} ({doc.get('profile')} profile): grid convergence, "
                 f"h = {', '.join(f'{1000 * x:.3g}' for x in doc['spacings'])} mm"
                 + (f" (first {len(qs)} outputs; {more} more in convergence.json)" if more > 0 else ""), fontsize=9)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# field snapshots from the run directories' VTU files (the paper's Figs. 4, 6, 8, 9)
# --------------------------------------------------------------------------------------------

@dataclass
class FieldSnapshot:
    """One run's field at one instant in the tank frame, as the report draws it: cells (polygons) or
    particles, read from the run's field snapshot (the contract of :mod:`workbench.rundir.snapshots`)."""

    label: str
    kind: str  # "cells" | "particles"
    pressure: np.ndarray
    polygons: np.ndarray | None = None  # (n, 4, 2) cell corners
    points: np.ndarray | None = None  # (n, 2) particle centres
    water: np.ndarray | None = None  # bool per cell / particle: water_fraction >= 1/2
    walls: np.ndarray | None = None  # (m, 2) wall particles
    surface: list[np.ndarray] = field(default_factory=list)
    source: str = ""


def read_field_snapshot(label: str, run_dir: Path, t: float) -> FieldSnapshot | None:
    """The field snapshot a run wrote at time t (``snapshots/field_t*.vtu``) and its surface polylines
    (surface_t*.vtu), or None when it wrote no field then; FieldProblem when the file breaks the contract."""
    import meshio

    folder = Path(run_dir) / "snapshots"
    f = field_path(folder, t)
    if not f.is_file():
        return None
    fld = read_field(f)
    surface = []
    sf = folder / f"{surface_stem(t)}.vtu"
    if sf.is_file():
        mesh = meshio.read(sf)
        for block in mesh.cells:
            if block.type == "line":
                surface.extend(list(mesh.points[block.data][:, :, :2]))  # segments: drawn as a LineCollection
    water = fld.water_fraction >= 0.5
    if fld.kind == "particles":
        fluid = ~fld.boundary
        return FieldSnapshot(label, "particles", fld.pressure[fluid & water], points=fld.points[fluid & water],
                             water=np.ones(int((fluid & water).sum()), bool), walls=fld.points[fld.boundary],
                             surface=surface, source=str(f))
    return FieldSnapshot(label, "cells", fld.pressure, polygons=fld.polygons, water=water, surface=surface,
                         source=str(f))


def field_snapshots(cmp: CaseComparison, t: float) -> plt.Figure | None:
    """Per solver, its pressure field at time t in the tank frame with its free surface, one shared
    colour scale, the probes marked (the paper's Figs. 4, 6, 8, 9)."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import Normalize

    snaps, unreadable = [], []
    for label, rec in cmp.runs.items():
        try:
            s = read_field_snapshot(label, rec.path, t)
        except (Exception, SystemExit) as err:  # a broken or non-conforming file: that panel is left out
            s = None
            unreadable.append(f"{label} ({type(err).__name__}: {str(err)[:80]})")
        if s is not None:
            snaps.append(s)
    if not snaps:
        if unreadable:
            raise ValueError("unreadable field snapshot(s): " + "; ".join(unreadable))
        return None
    wet = np.concatenate([s.pressure[s.water] for s in snaps if s.water is not None and s.water.any()] or [[0.0]])
    vmax = float(np.percentile(wet, 99.5)) if len(wet) else 1.0
    vmin = min(0.0, float(np.percentile(wet, 0.5)))
    norm = Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0)
    cmap = plt.get_cmap("viridis")
    L, H = cmp.case.tank.length, cmp.case.tank.height
    # show the tank up to a little above the highest water (all panels alike): a shallow layer in a
    # tall tank stays readable; the cut is said in the title
    tops = [float(np.max(s.points[:, 1])) for s in snaps if s.kind == "particles" and len(s.points)]
    tops += [float(np.max(s.polygons[s.water][:, :, 1])) for s in snaps if s.kind == "cells" and s.water.any()]
    tops += [float(np.max(np.asarray(seg)[:, 1])) for s in snaps for seg in s.surface]
    y_top = min(H, max(1.2 * max(tops, default=H), max((p.y for p in cmp.case.probes), default=0.0) + 0.08 * H))
    cut = y_top < 0.97 * H
    ncol = 2 if len(snaps) > 1 else 1
    nrow = int(np.ceil(len(snaps) / ncol))
    panel_w = 5.2
    panel_h = panel_w * y_top / L + 0.45
    fig, axes = plt.subplots(nrow, ncol, figsize=(panel_w * ncol + 1.2, panel_h * nrow + 0.6), dpi=110,
                             squeeze=False, layout="constrained")
    for ax, s in zip(axes.flat, snaps):
        ax.plot([0, L, L, 0, 0], [0, 0, H, H, 0], color="k", lw=0.8)
        if s.kind == "cells":
            pc_ = PolyCollection(s.polygons[s.water], array=s.pressure[s.water], cmap=cmap, norm=norm,
                                 edgecolors="none")
            ax.add_collection(pc_)
        else:
            size = max(0.5, 2000.0 / max(len(s.points), 1))
            ax.scatter(s.points[:, 0], s.points[:, 1], c=s.pressure, cmap=cmap, norm=norm, s=size, lw=0)
            if s.walls is not None and len(s.walls):
                ax.scatter(s.walls[:, 0], s.walls[:, 1], c="0.75", s=size * 0.5, lw=0)
        if s.surface:
            ax.add_collection(LineCollection(s.surface, colors="crimson", linewidths=0.9))
        for p in cmp.case.probes:
            ax.plot(p.x, p.y, marker="s", color="white", mec="k", ms=4, zorder=5)
            ax.annotate(p.name, (p.x, p.y), fontsize=6, xytext=(3, 3), textcoords="offset points", zorder=5)
        ax.set_aspect("equal")
        ax.set_xlim(-0.03 * L, 1.03 * L)
        ax.set_ylim(-0.04 * y_top, y_top if cut else 1.04 * H)
        ax.set_title(s.label + (" (particles)" if s.kind == "particles" else " (cells, water only)"), fontsize=8)
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(snaps):]:
        ax.set_visible(False)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes.ravel().tolist(), shrink=0.9, aspect=30,
                 label="gauge pressure (Pa), one scale for all panels")
    fig.suptitle(f"{cmp.case.name}: pressure field and free surface (red) at t = {t:g} s, tank frame; "
                 "squares = probes"
                 + (f"; shown up to y = {y_top:.3g} m of the tank's {H:g} m (nothing higher)" if cut else "")
                 + (f"\nleft out, unreadable: {'; '.join(unreadable)}" if unreadable else ""),
                 fontsize=9)
    return fig


def validation_figure(cmp: CaseComparison) -> plt.Figure | None:
    """|E| against u_val (ASME V&V 20) per solver and impact, peaks and impulses."""
    rows = cmp.validation
    if not rows:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4), dpi=110)
    for ax, quantity, unit in zip(axes, ("peak", "impulse"), ("Pa", "Pa s")):
        mine = [r for r in rows if r["quantity"] == quantity]
        solvers = list(dict.fromkeys(r["solver"] for r in mine))
        width = 0.8 / max(len(solvers), 1)
        for k, solver in enumerate(solvers):
            rs = [r for r in mine if r["solver"] == solver]
            x = np.array([r["impact"] for r in rs]) + (k - (len(solvers) - 1) / 2) * width
            ax.bar(x, [abs(r["E"]) for r in rs], width, color=_colour(solver), label=f"|E| {solver}")
            for xi, r in zip(x, rs):
                if r["u_val"] is not None:
                    ax.plot([xi - width / 2, xi + width / 2], [r["u_val"]] * 2, color="k", lw=1.5)
                elif r["u_D"] is not None:
                    ax.plot([xi - width / 2, xi + width / 2], [r["u_D"]] * 2, color="k", lw=1.0, ls=":")
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("impact")
        ax.set_ylabel(f"|S - D| ({unit})")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, axis="y")
        ax.set_title(f"{quantity}: bars |E|; black line u_val (dotted: u_D alone, u_num unknown)", fontsize=8)
    axes[0].legend(fontsize=6)
    fig.suptitle(f"{cmp.case.name}: comparison error against the validation uncertainty (ASME V&V 20)", fontsize=10)
    fig.tight_layout()
    return fig
