"""Validation uncertainty after ASME V&V 20-2009: per solver and experiment impact, the comparison
error E = S - D and the validation uncertainty u_val = sqrt(u_num^2 + u_D^2) (V&V 20 Eqs. 1-5 and
the input-parameter term u_input left out: the workbench does not vary the case's inputs).

- S: the solver's value (the matched impact's peak or impulse, :mod:`.case_compare`), D: the
  experiment's.
- u_num = sqrt(u_grid^2 + u_run^2), two independent parts:
  u_grid from a grid convergence study (:mod:`.convergence`) that holds this very run as one of its
  grids: GCI of that grid / 1.15; u_run, the run-to-run part, from the run's ensemble
  (:mod:`.ensembles`): the sample standard deviation of its members' values (the spread a chaotic
  impact shows under a negligible perturbation, which no grid study sees). With both unknown u_num is
  **unknown** (not zero), and so is u_val. With one part known, u_num is that part and the row says
  which is missing: |E| <= u_val is then still "within" (the missing part can only widen u_val),
  while "outside" needs u_grid (a run-to-run spread alone says nothing of the discretisation error).
- u_D: from the experiment's ``source.toml``, the table ``[details.standard_uncertainty]`` (standard,
  i.e. one-sigma, uncertainties): ``pressure_pa`` (absolute, Pa) and/or ``pressure_pct`` (relative,
  % of the value), ``impulse_pct``, ``time_s``, and ``basis`` (text: where the numbers come from). A
  pressure uncertainty p_u enters an impulse over a window of duration tau as p_u tau (an offset is
  common to all samples of a window). Against an envelope, each window's mean is only known to lie
  between its minimum and maximum: a uniform distribution, (p_max - p_min) / sqrt(12) per window,
  independent between windows, is added to the impulse's u_D. Without the table u_D is unknown.

A difference with |E| > u_val is larger than the uncertainties can explain (model error, or an
uncertainty that is not counted); |E| <= u_val is within them. With u_num unknown, |E| <= u_D still
shows the difference is within the uncertainties; otherwise nothing can be said.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

UNCERTAINTY_TABLE = "standard_uncertainty"


@dataclass(frozen=True)
class ExperimentUncertainty:
    pressure_pa: float | None = None
    pressure_pct: float | None = None
    impulse_pct: float | None = None
    time_s: float | None = None
    basis: str = ""

    @property
    def known(self) -> bool:
        return any(v is not None for v in (self.pressure_pa, self.pressure_pct, self.impulse_pct, self.time_s))

    def peak(self, value: float) -> float | None:
        """u_D of a peak pressure value (Pa)."""
        if self.pressure_pa is None and self.pressure_pct is None:
            return None
        return math.hypot(self.pressure_pa or 0.0, (self.pressure_pct or 0.0) / 100.0 * value)

    def impulse(self, value: float, duration: float, envelope_term: float = 0.0) -> float | None:
        """u_D of an impulse (Pa s) over a window of ``duration`` s."""
        parts = []
        if self.pressure_pa is not None or self.pressure_pct is not None:
            parts.append((self.pressure_pa or 0.0) * duration)
            parts.append((self.pressure_pct or 0.0) / 100.0 * value)
        if self.impulse_pct is not None:
            parts.append(self.impulse_pct / 100.0 * value)
        if not parts:
            return None
        return math.sqrt(sum(x * x for x in parts) + envelope_term ** 2)


def experiment_uncertainty(experiment) -> ExperimentUncertainty:
    """The experiment's standard uncertainties from its source.toml (none known without the table)."""
    if experiment is None:
        return ExperimentUncertainty()
    table = (experiment.meta.get("details") or {}).get(UNCERTAINTY_TABLE) or {}

    def number(key: str) -> float | None:
        v = table.get(key)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    return ExperimentUncertainty(number("pressure_pa"), number("pressure_pct"), number("impulse_pct"),
                                 number("time_s"), str(table.get("basis", "")))


def envelope_shape_uncertainty(t: np.ndarray, p_min: np.ndarray, p_max: np.ndarray, start: float, end: float) -> float:
    """Standard uncertainty (Pa s) of an impulse over [start, end] from an envelope: each window's
    mean lies somewhere between its minimum and maximum (uniform), windows independent."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0
    width = float(np.median(np.diff(t)))
    inside = (t >= start - 0.5 * width) & (t <= end + 0.5 * width)
    spread = (np.asarray(p_max)[inside] - np.asarray(p_min)[inside]) / math.sqrt(12.0)
    return float(width * math.sqrt(float(np.sum(spread ** 2))))


def verdict(error: float, u_val: float | None, u_d: float | None, grid_known: bool = True) -> str:
    if u_val is not None:
        if abs(error) <= u_val:
            return "within"
        return "outside" if grid_known else "unknown"
    if u_d is not None and abs(error) <= u_d:
        return "within"
    return "unknown"


def combined_numerical_uncertainty(u_grid: float | None, grid_source: str, u_run: float | None,
                                   n_members: int) -> tuple[float | None, str]:
    """(u_num, where it comes from): u_grid and u_run combined in quadrature (independent parts)."""
    run_source = (f"run-to-run std of {n_members} ensemble members" if u_run is not None
                  else "run-to-run part not measured (no ensemble)")
    if u_grid is None and u_run is None:
        return None, f"{grid_source}; {run_source}"
    if u_grid is not None and u_run is not None:
        return math.hypot(u_grid, u_run), f"{grid_source} (+) {run_source}"
    if u_grid is not None:
        return u_grid, f"{grid_source}; {run_source}"
    return u_run, f"{run_source}; grid part unknown ({grid_source})"


def validation_rows(comparison, studies: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (probe, solver, impact, quantity) against an experiment: S, D, E, u_num, u_D, u_val."""
    from .convergence import numerical_uncertainty
    from .ensembles import run_to_run_uncertainty

    exp = comparison.experiment
    u_exp = experiment_uncertainty(exp)
    rows = []
    for pc in comparison.probes:
        if pc.reference_kind != "experiment" or pc.reference is None:
            continue
        ref = pc.reference
        for solver, df in pc.impacts.items():
            run = comparison.runs.get(solver)
            key = run.path.name if run is not None else ""
            for k, r in enumerate(df.itertuples()):
                ref_m = pc.reference_measures[k] if k < len(pc.reference_measures) else None
                for quantity, s_value, d_value, unit in (("peak", r.p, r.p_ref, "Pa"),
                                                         ("impulse", r.impulse, r.impulse_ref, "Pa s")):
                    if s_value is None or d_value is None or not (np.isfinite(s_value) and np.isfinite(d_value)):
                        continue
                    if quantity == "peak":
                        u_d = u_exp.peak(float(d_value))
                    else:
                        duration = ref_m.window.duration if ref_m is not None else 0.0
                        env = (envelope_shape_uncertainty(ref.t, ref.p_min, ref.p, ref_m.window.start, ref_m.window.end)
                               if ref.kind == "envelope" and ref_m is not None else 0.0)
                        u_d = u_exp.impulse(float(d_value), duration, env)
                    u_grid, grid_source = numerical_uncertainty(studies, solver, key,
                                                                f"{pc.probe} impact {int(r.impact)} {quantity}")
                    u_run, n_members = run_to_run_uncertainty(pc.members.get(solver, []), int(r.impact), quantity)
                    u_num, num_source = combined_numerical_uncertainty(u_grid, grid_source, u_run, n_members)
                    u_val = math.hypot(u_num, u_d) if u_num is not None and u_d is not None else None
                    error = float(s_value) - float(d_value)
                    rows.append({"probe": pc.probe, "solver": solver, "impact": int(r.impact), "quantity": quantity,
                                 "unit": unit, "S": float(s_value), "D": float(d_value), "E": error,
                                 "E_pct": 100.0 * error / float(d_value) if d_value else None,
                                 "u_num": u_num, "u_grid": u_grid, "u_run": u_run, "u_num_source": num_source,
                                 "u_D": u_d, "u_val": u_val,
                                 "verdict": verdict(error, u_val, u_d, grid_known=u_grid is not None)})
    return rows


def validation_sentences(rows: list[dict[str, Any]], basis: str) -> dict[str, str]:
    """Per solver, one plain sentence on which differences exceed the validation uncertainty."""
    out = {}
    for solver in dict.fromkeys(r["solver"] for r in rows):
        mine = [r for r in rows if r["solver"] == solver]
        outside = [r for r in mine if r["verdict"] == "outside"]
        within = [r for r in mine if r["verdict"] == "within"]
        unknown = [r for r in mine if r["verdict"] == "unknown"]

        def names(rs):
            return ", ".join(f"impact {r['impact']} {r['quantity']} ({r['E_pct']:+.0f} %)" for r in rs[:6]) + \
                (" ..." if len(rs) > 6 else "")

        parts = []
        if outside:
            parts.append(f"larger than u_val: {names(outside)}")
        if within:
            parts.append(f"within the uncertainties: {names(within)}")
        if unknown:
            no_study = [r for r in unknown if r.get("u_grid") is None and r["u_num_source"].startswith("no convergence")]
            unconverged = [r for r in unknown if r.get("u_grid") is None and r not in no_study]
            why = []
            if no_study:
                why.append(f"{len(no_study)} without a convergence study of this run")
            if unconverged:
                why.append(f"{len(unconverged)} whose grid study oscillates or diverges, so it gives no u_grid")
            if len(no_study) + len(unconverged) < len(unknown):
                why.append(f"{len(unknown) - len(no_study) - len(unconverged)} without u_D")
            partial = [r for r in unknown if r.get("u_run") is not None]
            if partial:
                why.append(f"{len(partial)} with only the run-to-run part of u_num (the ensemble's)")
            parts.append(f"{len(unknown)} difference(s) cannot be judged (" + "; ".join(why) + ")")
        out[solver] = f"{solver}: " + "; ".join(parts) + "."
    return out
