"""Physics of ``mps-enhanced`` (docs/mps.md, "mps-enhanced"): a tank at rest, free sloshing, forced
sway below resonance against linear theory, the Martin & Moyce dam break.

Every run goes through the real pipeline (case file -> runner -> run directory). The long runs
are validate-marked (``WORKBENCH_VALIDATE=1 pytest -m validate``).
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from helpers import FREE_SLOSHING_SPACING, dam_break_front, free_sloshing_case
from published import DAM_BREAK_WIDTH, MARTIN_MOYCE_FRONT_TOLERANCE, MARTIN_MOYCE_N2_2, write_dam_break_case
from workbench.execution.runner import run_case
from workbench.model.case import BUILTIN_DIR, case_from_dict, load_case
from workbench.model.theory import natural_periods
from workbench.signals.measures import oscillation_period

SOLVER = "mps-enhanced"
RHO_G = 998.2 * 9.81
DEPTH = 0.12
#: wall probes of the tank at rest, on wall-particle rows at 6 mm (so that the mean over the wall
#: particles within 1 l0, the probe's definition, is centred on the probe)
REST_PROBES = {"P024": 0.024, "P060": 0.060}


def _case1_dict(**changes) -> dict:
    raw = tomllib.loads((BUILTIN_DIR / "case1.toml").read_text())
    raw.pop("experiment", None)
    raw["run"]["snapshot_times"] = []
    raw.update(changes)
    return raw


def _rest_run(runs_root, end_time: float, spacing: float = 0.006):
    raw = _case1_dict(motion={"type": "none"})
    raw["probes"] = [{"name": name, "x": x, "y": y} for name, y in REST_PROBES.items() for x in (0.0,)] + [
        {"name": name + "_right", "x": 1.2, "y": y} for name, y in REST_PROBES.items()]
    raw["run"]["end_time"] = end_time
    rec = run_case(case_from_dict(raw), SOLVER, {"resolution": spacing}, runs_root=runs_root,
                   show_progress=False).record
    assert rec.complete
    return rec


def _check_rest(rec, p90_bound: float, late_from: float, tenths: int | None = None):
    """Mean wall pressure within 2 % of rho g (h - y) at both heights and both walls after
    ``late_from``, and the 90th-percentile fluid speed below ``p90_bound`` sqrt(g h) in every tenth
    of the run (the first ``tenths`` only, when given), with no burst at the start (the first tenths
    no faster than the rest)."""
    df = rec.probes()
    late = df[df.t >= late_from]
    for name, y in REST_PROBES.items():
        for probe in (name, name + "_right"):
            assert late[probe].mean() == pytest.approx(RHO_G * (DEPTH - y), rel=0.02), probe
    scale = math.sqrt(9.81 * DEPTH)
    p90 = np.array(rec.meta["details"]["p90_fluid_speed_by_tenth_m_s"])
    assert p90[:tenths].max() < p90_bound * scale, p90.round(4)
    assert p90[:3].max() <= p90[3:].max() * 1.05, p90.round(4)  # no rearrangement burst at the start
    assert rec.meta["counts"]["fluid_particles"] == 3980 and rec.meta["counts"]["particles"] == 5804
    centre = pd.read_csv(rec.path / "centre_of_mass.csv")
    assert np.abs(centre.x_m - 0.6).max() < 1e-3
    return p90


def test_enhanced_hydrostatic_tank_at_rest_first_second(runs_root):
    """Case1's layer at rest, 6 mm, 1 s (default suite; the 3 s run below is validate-marked):
    the wall pressure at y = 0.024 and 0.06 m on both walls averages rho g (h - y) within 2 %
    (measured, version 5: +0.8 % and +1.3 %; version 1, Eq. (8) at 4 l0: +0.5 % and +0.9 %), and the
    bulk of the fluid (90th-percentile speed) stays below 0.01 sqrt(g h) = 10.8 mm/s through the
    first 0.7 s (measured, version 5: at most 0.0090 sqrt(g h) there). Over the whole second it
    reaches 0.0111 (version 4: 0.0100; the test below): the price of the wall-normal shifting, which
    no longer pins the bottom row in the wall lattice's valleys (docs/mps.md, "Shifting along the
    walls"). The present scheme's lattice rearranges within 0.3 s and reaches 27-93 mm/s."""
    _check_rest(_rest_run(runs_root, 1.0), 0.01, 0.3, tenths=7)


@pytest.mark.validate
@pytest.mark.xfail(strict=True, reason="measured shortfall (docs/mps.md, 'Shifting along the walls'): with the "
                                        "wall-normal shifting the 90th-percentile speed reaches 0.0111 sqrt(g h) in "
                                        "the last tenth of the first second, above the issue's 0.01")
def test_enhanced_hydrostatic_tank_at_rest_whole_first_second(runs_root):
    """Issue 25's bound over the whole first second: 90th-percentile speed below 0.01 sqrt(g h) in
    every tenth. Strict xfail since version 5 (0.0111 measured; 0.00995 with ``shifting_walls=full``):
    if it starts to hold, this test fails and the docs and the xfail must be updated."""
    _check_rest(_rest_run(runs_root, 1.0), 0.01, 0.3)


@pytest.mark.validate
@pytest.mark.xfail(strict=True, reason="measured shortfall (docs/mps.md): the 90th-percentile speed creeps up to "
                                        "0.015 sqrt(g h) by 3 s (version 5; version 4: 0.012), above the 0.01 of "
                                        "the requirement")
def test_enhanced_hydrostatic_tank_at_rest_three_seconds(runs_root):
    """The requirement of issue 14 over 3 s: pressure within 2 % at two heights, 90th-percentile
    speed below 0.01 sqrt(g h) throughout. Strict xfail: the pressure holds (the first assertion
    group passes), the speed bound does not (16 mm/s at 3 s, measured); if it starts to hold, this
    test fails and the docs and the xfail must be updated."""
    _check_rest(_rest_run(runs_root, 3.0), 0.01, 0.5)


@pytest.mark.validate
def test_enhanced_noise_at_rest_falls_with_the_spacing(runs_root):
    """The fluid's spurious speed at rest is a discretisation error that converges: case1's layer at
    rest for 1 s, the largest 90th-percentile speed of the ten tenths at 8 and 4 mm (15 and 30 rows
    over the depth; measured 0.0126 and 0.0072 sqrt(g h), order 0.8; about 0.23 sqrt(g h) / N
    across three tanks, docs/mps.md "Tanks of one's own"). Asserted: order above 0.5, and at 4 mm the
    issue's 0.01 sqrt(g h) holds over the whole first second."""
    scale = math.sqrt(9.81 * DEPTH)
    coarse, fine = (max(_rest_run(runs_root, 1.0, spacing).meta["details"]["p90_fluid_speed_by_tenth_m_s"]) / scale
                    for spacing in (0.008, 0.004))
    order = math.log(coarse / fine) / math.log(2.0)
    assert order > 0.5, (coarse, fine, order)
    assert fine < 0.01, fine


def _free_sloshing_period(runs_root, tmp_path, spacing: float) -> dict:
    case = free_sloshing_case(tmp_path, 7.5)
    rec = run_case(case, SOLVER, {"resolution": spacing}, runs_root=runs_root, show_progress=False).record
    assert rec.complete
    centre = pd.read_csv(rec.path / "centre_of_mass.csv")
    free = centre[centre.t >= 0.8]
    fit = oscillation_period(free.t.to_numpy(), free.x_m.to_numpy(), band=(0.2, 1.0))
    assert fit["explained"] > 0.9, fit  # a clean oscillation, not noise
    # neither damped away nor growing: the laminar boundary-layer damping of this mode is about
    # 0.005 /s (rate ~ omega sqrt(nu / (2 omega)) / (2 h)), and the fitted rate scatters by about
    # +-0.02 /s between fit windows of the same record (measured at 6 mm: -0.010 from 0.8 s,
    # +0.009 over 0.8-4 s, -0.020 over 4-7.5 s); 0.05 /s is a 30 % change of the amplitude over the
    # record, which a scheme that feeds or eats the wave's energy shows at once (Eq. (4) as printed:
    # 0.18-0.27 /s)
    assert abs(fit["decay"]) < 0.05, fit
    return fit


@pytest.mark.validate
@pytest.mark.parametrize("spacing, tolerance", [(FREE_SLOSHING_SPACING, 0.03), (0.010, 0.05)], ids=["6mm", "10mm"])
def test_enhanced_small_amplitude_free_sloshing_period(runs_root, tmp_path, spacing, tolerance):
    """After a 10 mm sway step the layer sloshes freely; the period of the centre of mass (from
    t = 0.8 s) is within 3 % (6 mm) and 5 % (10 mm) of the linear first mode, 2.248 s. Measured:
    2.259 s (+0.5 %) at 6 mm, 2.280 s (+1.4 %) at 10 mm. The present scheme as printed gives
    1.774 s at 6 mm (-21 %; test_mps_physics)."""
    expected = float(natural_periods(1.2, 0.12, 9.81, 1)[0])
    fit = _free_sloshing_period(runs_root, tmp_path, spacing)
    assert fit["period"] == pytest.approx(expected, rel=tolerance), fit


@pytest.mark.validate
def test_enhanced_dam_break_surge_front_follows_martin_and_moyce(runs_root, tmp_path):
    """The collapsing column (Koshizuka & Oka's geometry, l0 = a / 40): the foremost fluid particle
    within the band every solver is held to (MARTIN_MOYCE_FRONT_TOLERANCE) of Martin & Moyce."""
    a = DAM_BREAK_WIDTH
    path, times = write_dam_break_case(tmp_path / "dam.toml", end_time=0.26)
    rec = run_case(load_case(path), SOLVER, {"resolution": a / 40}, runs_root=runs_root, show_progress=False).record
    assert rec.complete
    z = np.array([dam_break_front(rec.path, t) / a for t in times])
    assert np.all(np.diff(z) > 0), z
    tolerance = MARTIN_MOYCE_FRONT_TOLERANCE * MARTIN_MOYCE_N2_2[:, 1]
    assert np.all(np.abs(z - MARTIN_MOYCE_N2_2[:, 1]) <= tolerance), (z.round(3), MARTIN_MOYCE_N2_2[:, 1], tolerance)


#: forced sway below resonance: amplitude (m) and period (s; the first mode is 2.248 s)
SWAY_AMPLITUDE, SWAY_PERIOD, SWAY_END = 0.01, 3.0, 12.0
SWAY_PROBES = {"left_y020": (0.0, 0.02), "left_y060": (0.0, 0.06), "right_y020": (1.2, 0.02)}


def _harmonic_amplitude(t: np.ndarray, p: np.ndarray, omega: float, omega_free: float) -> float:
    """Amplitude of p at the forcing frequency omega, fitted together with a mean, a trend and the
    free first mode (the transient of the start, undamped in linear theory)."""
    columns = [np.ones_like(t), t - t.mean(), np.sin(omega * t), np.cos(omega * t), np.sin(omega_free * t),
               np.cos(omega_free * t)]
    coefficients, *_ = np.linalg.lstsq(np.column_stack(columns), p, rcond=None)
    return float(np.hypot(coefficients[2], coefficients[3]))


@pytest.mark.validate
def test_enhanced_forced_sway_below_resonance_matches_linear_theory(runs_root):
    """Case1's tank and layer swayed by 10 mm at T = 3.0 s (omega / omega_1 = 0.75, a wave of a
    few mm: linear) for 12 s, 10 mm spacing: the wall-pressure amplitude at the forcing frequency,
    fitted from t = 3 s together with the free first mode, is within 10 % of the linear solver's at
    three wall points. Measured: 54.4, 53.9, 54.9 Pa against 52.4, 52.7, 52.4 Pa (+2 to +5 %)."""
    raw = _case1_dict(motion={"type": "sway", "amplitude": SWAY_AMPLITUDE, "period": SWAY_PERIOD})
    raw["probes"] = [{"name": name, "x": x, "y": y} for name, (x, y) in SWAY_PROBES.items()]
    raw["run"]["end_time"] = SWAY_END
    case = case_from_dict(raw)
    linear = run_case(case, "linear", runs_root=runs_root, show_progress=False).record
    enhanced = run_case(case, SOLVER, {"resolution": 0.01}, runs_root=runs_root, show_progress=False).record
    assert linear.complete and enhanced.complete
    omega, omega_free = 2 * np.pi / SWAY_PERIOD, 2 * np.pi / float(natural_periods(1.2, 0.12, 9.81, 1)[0])
    for name in SWAY_PROBES:
        amplitudes = []
        for rec in (linear, enhanced):
            df = rec.probes()
            window = df[df.t >= 3.0]
            amplitudes.append(_harmonic_amplitude(window.t.to_numpy(), window[name].to_numpy(), omega, omega_free))
        assert amplitudes[1] == pytest.approx(amplitudes[0], rel=0.10), (name, amplitudes)
