"""Verification checks: small cases with a known answer, run by every solver of the plan.

Each check is an ordinary case file under ``workbench/verification/cases/`` (not one of the
validation tanks, so nothing is tuned to them), a grid or particle spacing that every solver uses
for it, and a function that measures one number from the run directory, the solver's own record,
with a bound and the reason for the bound. ``workbench validate`` runs them beside the validation
cases; the report opens with the table solver x check. A solver that fails a check is still
reported: the table says so plainly.

The checks are registered by the :func:`verification_check` decorator, so the list is the code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from workbench.model.case import Case, load_case
from workbench.model.theory import natural_periods
from workbench.rundir.directory import RunRecord
from workbench.rundir.snapshots import read_surface, surface_stem
from workbench.signals.measures import oscillation_period

from .published import MARTIN_MOYCE_FRONT_TOLERANCE, MARTIN_MOYCE_N2_2, martin_moyce_times

CASE_DIR = Path(__file__).resolve().parent / "cases"


@dataclass
class Measurement:
    """What a check measured: ``value`` in the check's unit (None when it could not be measured)."""

    value: float | None
    details: dict[str, Any] = field(default_factory=dict)
    note: str = ""


@dataclass(frozen=True)
class Check:
    name: str
    title: str
    case_file: str
    #: particle spacing / cell size (m) every solver runs the check at
    spacing: float
    quantity: str
    unit: str
    #: the check passes when value <= bound
    bound: float
    reason: str
    measure: Callable[[Case, RunRecord], Measurement]

    @property
    def case_path(self) -> Path:
        return CASE_DIR / self.case_file

    def case(self) -> Case:
        return load_case(self.case_path)

    @property
    def bound_text(self) -> str:
        return f"<= {self.bound:g} {self.unit}".rstrip()


CHECKS: dict[str, Check] = {}


def verification_check(*, name: str, title: str, case_file: str, spacing: float, quantity: str, unit: str,
                       bound: float, reason: str):
    """Register the decorated measuring function as a verification check."""

    def register(fn: Callable[[Case, RunRecord], Measurement]) -> Callable[[Case, RunRecord], Measurement]:
        if name in CHECKS:
            raise ValueError(f"verification check {name!r} registered twice")
        CHECKS[name] = Check(name, title, case_file, spacing, quantity, unit, bound, reason, fn)
        return fn

    return register


# --------------------------------------------------------------------------------------------
# the checks
# --------------------------------------------------------------------------------------------


@verification_check(
    name="hydrostatic", title="tank at rest: hydrostatic wall pressure", case_file="at_rest.toml", spacing=0.01,
    quantity="largest |mean p - rho g (h - y)| / (rho g (h - y)) over the wall probes, second half of the run",
    unit="%", bound=2.0,
    reason="a fluid at rest carries exactly rho g (h - y); 2 % leaves room for how a solver places its probe "
           "value at 12 cells or particles over the depth, and is far below what a wrong gravity, a lost "
           "volume or a pressure bias from the pressure equation gives")
def hydrostatic_wall_pressure(case: Case, run: RunRecord) -> Measurement:
    rho_g = case.fluid.density * case.gravity
    depth = case.water.depth
    probes = run.probes()
    late = probes[probes["t"] >= 0.5 * case.run.end_time]
    errors = {}
    for p in case.probes:
        head = depth - p.y
        if head <= 0:
            continue
        errors[p.name] = 100.0 * (float(late[p.name].mean()) - rho_g * head) / (rho_g * head)
    if not errors:
        return Measurement(None, note="no probe below the still water level")
    worst = max(errors, key=lambda k: abs(errors[k]))
    return Measurement(abs(errors[worst]), {"error_pct_by_probe": {k: round(v, 3) for k, v in errors.items()},
                                            "worst_probe": worst})


#: the free-sloshing case's step motion ends at 0.5 s; the fit starts a little later
FREE_SLOSHING_FROM_S = 0.8


@verification_check(
    name="free_sloshing", title="small-amplitude free sloshing: mode-1 period", case_file="free_sloshing.toml",
    spacing=0.01,
    quantity="|T / T_linear - 1|, T from a decaying-sinusoid fit to the solver's record after the step "
             "(centre of mass where the solver records it, else left minus right wall pressure at the bottom)",
    unit="%", bound=3.0,
    reason="the wave is a few per cent of the depth, so linear theory (omega^2 = g k tanh(k h)) holds to well "
           "under 1 %; 3 % leaves the discretisation error of 10 cells or particles over the depth")
def free_sloshing_period(case: Case, run: RunRecord) -> Measurement:
    expected = float(natural_periods(case.tank.length, case.water.depth, case.gravity, 1)[0])
    record = run.centre_of_mass()  # the cleanest sloshing record, where the solver keeps one
    if record is not None:
        t, signal, source = record["t"].to_numpy(), record["x_m"].to_numpy(), "centre of mass x"
    else:
        probes = run.probes()
        left = min((p for p in case.probes if p.wall == "left"), key=lambda p: p.y)
        right = min((p for p in case.probes if p.wall == "right"), key=lambda p: p.y)
        t = probes["t"].to_numpy()
        signal = (probes[left.name] - probes[right.name]).to_numpy()
        source = f"wall pressure {left.name} - {right.name}"
    keep = t >= FREE_SLOSHING_FROM_S
    fit = oscillation_period(t[keep], signal[keep], band=(0.3 / expected, 3.0 / expected))
    details = {"period_s": fit["period"], "linear_period_s": expected, "record": source,
               "fit_explains": round(fit["explained"], 3), "decay_per_s": fit["decay"]}
    if not np.isfinite(fit["period"]) or fit["explained"] < 0.5:
        return Measurement(None, details, note=f"no clean oscillation in the {source} (the fit explains "
                                               f"{100 * fit['explained']:.0f} % of its variance)")
    details["period_error_pct"] = 100.0 * (fit["period"] / expected - 1.0)
    return Measurement(abs(details["period_error_pct"]), details)


# The same measurement on a deep layer. Why a second tank: a solver's error at the bottom (a layer
# that lags, an effective depth short by part of a spacing) lengthens a shallow wave's period and
# hardly moves a deep one's, an error at the free surface (a spurious stiffness) does the opposite;
# on one tank the two can cancel. mps-enhanced at 10 mm, means of four members: +1.1 % on the
# shallow check's tank, -2.2 % on this one, +2.9 % on a shallower one of h/L = 0.05 (docs/mps.md,
# "Tanks of one's own").
verification_check(
    name="free_sloshing_deep", title="small-amplitude free sloshing, deep layer (h/L = 0.42): mode-1 period",
    case_file="free_sloshing_deep.toml", spacing=0.01,
    quantity="|T / T_linear - 1| as in free_sloshing, on a 0.6 m tank with 0.25 m of water (kh = 1.31)",
    unit="%", bound=3.0,
    reason="the wave is a small fraction of its length (k a ~ 0.03), so linear theory holds to well under "
           "1 %; 3 % leaves the discretisation error of 25 cells or particles over the depth and 60 along it")(
    free_sloshing_period)


@verification_check(
    name="dam_break", title="dam break: surge front against Martin & Moyce (1952)", case_file="dam_break.toml",
    spacing=0.146 / 30,
    quantity="largest |Z / Z_measured - 1| of the surge front Z = x / a (largest x of the free surface) at "
             "the four measured instants, with the gate's release delay of 0.175 in T",
    unit="%", bound=100.0 * MARTIN_MOYCE_FRONT_TOLERANCE,
    reason="the measured fronts scatter by a few per cent and the tank floor here is free-slip; a wrong "
           "gravity, a stuck, leaking or exploding front is far outside 10 % "
           "(workbench/verification/published.py gives the data and the delay)")
def dam_break_front(case: Case, run: RunRecord) -> Measurement:
    width = case.water.boxes[0].x[1] - case.water.boxes[0].x[0]
    fronts = []
    for t in martin_moyce_times(case.gravity, width):
        f = run.path / "snapshots" / f"{surface_stem(t)}.csv"
        if not f.is_file():
            return Measurement(None, note=f"no free-surface snapshot at t = {t:g} s")
        _, lines = read_surface(f)
        pieces = [line for line in lines if len(line)]
        if not pieces:
            return Measurement(None, note=f"empty free-surface snapshot at t = {t:g} s")
        fronts.append(max(float(np.max(line[:, 0])) for line in pieces) / width)
    z = np.array(fronts)
    measured = MARTIN_MOYCE_N2_2[:, 1]
    errors = 100.0 * (z / measured - 1.0)
    details = {"front_Z": [round(v, 3) for v in z], "measured_Z": measured.tolist(),
               "error_pct": [round(v, 2) for v in errors]}
    if not np.all(np.diff(z) > 0):
        return Measurement(None, details, note=f"the front does not advance: Z = {np.round(z, 3).tolist()}")
    return Measurement(float(np.abs(errors).max()), details)
