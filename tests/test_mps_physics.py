"""MPS physics: hydrostatics, present vs traditional pressure noise, free sloshing period, dam break.

Every run goes through the real pipeline (case file -> runner -> run directory).
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from helpers import FREE_SLOSHING_SPACING, dam_break_front, free_sloshing_case
from published import DAM_BREAK_WIDTH, MARTIN_MOYCE_FRONT_TOLERANCE, MARTIN_MOYCE_N2_2, write_dam_break_case
from workbench.model.case import BUILTIN_DIR, case_from_dict, load_case
from workbench.signals.measures import high_frequency_share, oscillation_period
from workbench.model.theory import natural_periods
from workbench.execution.runner import run_case
from workbench.compare.case_compare import pooled_high_frequency_share

RHO_G = 998.2 * 9.81


def _case1_dict(**changes) -> dict:
    """case1.toml as a dict with some sections replaced (no experiment, no snapshots)."""
    raw = tomllib.loads((BUILTIN_DIR / "case1.toml").read_text())
    raw.pop("experiment", None)
    raw["run"]["snapshot_times"] = []
    for key, value in changes.items():
        raw[key] = value
    return raw


def test_high_frequency_index_separates_noise_from_a_smooth_signal():
    t = np.arange(0.0, 1.0, 0.001)
    smooth = np.cos(2 * np.pi * 2.0 * t)  # no linear trend over whole periods
    noisy = smooth + 0.5 * np.sin(2 * np.pi * 120.0 * t)
    assert high_frequency_share(t, [smooth]) < 0.01
    assert high_frequency_share(t, [noisy]) == pytest.approx(0.2, abs=0.03)  # energy 0.125 of 0.625


def _hydrostatic_run(runs_root, **settings):
    raw = _case1_dict(motion={"type": "none"})
    raw["run"]["end_time"] = 1.0
    rec = run_case(case_from_dict(raw), "mps", {"resolution": 0.006, **settings}, runs_root=runs_root,
                   show_progress=False).record
    assert rec.complete
    return rec


def test_hydrostatic_tank_at_rest_divergence_source(runs_root):
    """The present scheme with the divergence-only source (Eq. (11) with gamma = 0), case1's layer at
    rest, 6 mm, 1 s: P1 and P3 average rho g (h - y) within 2 % over the second half (measured
    -0.4 %). With the paper's gamma = 0.01 the density term lifts the layer after the lattice
    rearranges (next test)."""
    late = _hydrostatic_run(runs_root, gamma=0.0).probes().query("t >= 0.5")
    for name in ("P1", "P3"):
        assert late[name].mean() == pytest.approx(RHO_G * (0.12 - 0.02), rel=0.02), name


def test_hydrostatic_tank_at_rest(runs_root):
    """Case1's tank and layer, no motion, 1 s at 6 mm, present scheme as printed (gamma = 0.01): P1
    and P3 (0.02 m up the side walls) average rho g (h - y) within 10 % over the second half, the
    first probe row (t = 0) is the hydrostatic pressure of the initial PPE within 5 %, no particle
    leaves the tank (a run fails if one does), and the spurious speed stays within the stated bounds.

    Why 10 % and not the 5 % of the first version: once the square lattice has rearranged (below),
    the disordered particles' number density is higher than the lattice n0 at the same spacing, and
    the gamma term of Eq. (11) expands the layer towards n0: the water stands higher and the wall
    pressure is +3.8 % to +6.7 % over four runs here (the rearrangement is chaotic), against -0.4 %
    with gamma = 0 (previous test).

    The bound on the spurious speed. The initial square lattice is not a stable equilibrium of the
    present scheme: Eq. (4) makes every pair repel with a force ~ (p_i + p_j) W(r) / r, and a row
    shifted sideways by delta between its neighbour rows is pushed on by the particles straight
    across (W(l0) / l0^2 each) more than it is held back by the diagonal ones (W'(sqrt2 l0) /
    (sqrt2 l0) each): the net stiffness is +0.53 delta / l0^2 for Eq. (6) with re = 2.1 l0 (+0.74
    for Eq. (5); re = 3.1 l0 does not change the sign), i.e. the shear mode grows at
    sigma = sqrt(0.53 D (p_i + p_j) / (rho n0)) / l0, about 70 /s at the bottom at 10 mm (measured:
    57 /s), starting from the corners. The lattice then rearranges once, and the
    energy set free is a fraction of the pressure work p / rho, so the speed scales with
    sqrt(p / rho) ~ sqrt(g h) and not with l0 (0.20 sqrt(g h) at both 10 mm and 6 mm). Nothing but
    viscosity and the collision model damps it afterwards. Hence the bounds: the fastest particle
    below 0.25 sqrt(g h) over the run and below 0.15 sqrt(g h) in its last fifth, and the bulk
    (90th percentile) below 0.15 sqrt(g h) throughout (measured at 6 mm: 0.20, 0.14 and 0.08)."""
    rec = _hydrostatic_run(runs_root)
    df = rec.probes()
    late = df[df.t >= 0.5]
    for name, y in (("P1", 0.02), ("P3", 0.02)):
        expected = RHO_G * (0.12 - y)
        assert late[name].mean() == pytest.approx(expected, rel=0.10), name
    assert df.P1.iloc[0] == pytest.approx(RHO_G * (0.12 - 0.02), rel=0.05)
    speed_scale = math.sqrt(9.81 * 0.12)
    by_tenth = rec.meta["details"]["max_fluid_speed_by_tenth_m_s"]
    assert max(by_tenth) < 0.25 * speed_scale
    assert max(by_tenth[-2:]) < 0.15 * speed_scale
    assert max(rec.meta["details"]["p90_fluid_speed_by_tenth_m_s"]) < 0.15 * speed_scale
    assert rec.meta["counts"]["fluid_particles"] == 3980 and rec.meta["counts"]["particles"] == 5804
    # the layer stays centred (the case is mirror-symmetric; measured 7e-6 m) and keeps its height
    # (measured: the centre of mass sank 8e-5 m)
    centre = pd.read_csv(rec.path / "centre_of_mass.csv")
    assert len(centre) == len(df)
    assert np.abs(centre.x_m - 0.6).max() < 1e-3
    assert abs(centre.y_m.iloc[-1] - centre.y_m.iloc[0]) < 1e-3


def test_present_scheme_has_less_high_frequency_pressure_than_traditional(runs_root):
    """Case 1's sway, the first 1.2 s at 10 mm: the share of the probe pressures' fluctuation energy
    above 50 Hz (pooled over P1-P4, window 0.2-1.2 s) is less than half as large for the present
    scheme (Eqs. (4), (6), (11), (13)-(14)) as for the traditional (Eqs. (3), (5), (10), (12)).

    Both run with their defaults: the same time step, collision model, clipping and solver; the
    traditional uses Koshizuka & Oka's minimum-pressure reference in Eq. (3) and the Eq. (10) source
    as printed (no relaxation factor), see docs/mps.md. The enhanced scheme is held to the same
    bound against the traditional one."""
    case = load_case("case1").with_end_time(1.2)
    shares = {}
    for solver in ("mps", "mps-traditional", "mps-enhanced"):
        rec = run_case(case, solver, {"resolution": 0.01}, runs_root=runs_root, show_progress=False).record
        assert rec.complete
        # the report's index (the runs table, metrics.json pooled_hf_energy_share), from t = 0.2 s
        shares[solver] = pooled_high_frequency_share(case, rec, t_from=0.2)
    assert shares["mps"] < 0.5 * shares["mps-traditional"], shares
    # the enhanced scheme is as smooth with water's own compressibility, where the present scheme
    # needs kappa = 1e-7 (docs/mps.md); measured 0.015 / 0.93 / 0.0024
    assert shares["mps-enhanced"] < 0.5 * shares["mps-traditional"], shares


def test_dominant_period_of_a_noisy_decaying_sinusoid():
    rng = np.random.default_rng(1)
    t = np.arange(0.8, 7.5, 0.001)
    signal = 80 * np.exp(-0.1 * t) * np.sin(2 * np.pi * t / 2.248 + 0.3) + rng.normal(0, 300, len(t))
    assert oscillation_period(t, signal, band=(0.2, 1.0))["period"] == pytest.approx(2.248, rel=0.01)


@pytest.mark.validate
def test_present_scheme_as_printed_sloshes_too_fast_by_its_pressure_proportional_repulsion(runs_root, tmp_path):
    """A known property of the paper's present scheme, kept as printed (docs/mps.md, "Known
    limitation: with Eq. (4) small-amplitude sloshing is too fast"): after a small sway step the
    layer sloshes freely with a period of the centre of mass x(t) (from t = 0.8 s, about 3 periods;
    :func:`oscillation_period`) between 0.75 and 0.90 of the linear first mode (2.248 s) at 6 mm.
    Measured: 1.774 s, 0.789 of it (and 1.567 s, 0.70, at 10 mm). The cause is the repulsion of
    Eq. (4), proportional to the absolute pressure: it gives the particle ensemble a shear stiffness
    of the order of the pressure. A period outside this band means the scheme changed; the
    requirement itself (3 %) is met by mps-enhanced (test_mps_enhanced.py).

    The centre of mass, not the wall pressures: the left-minus-right pressure of the probes carries
    ~ 80 Pa of mode 1 under ~ 300 Pa of particle noise, and a fit to it explained as little as 3 %
    of its variance; the centre of mass is the mean of all fluid particles (fit: 95 % or more).
    validate-marked: about 10 000 steps at 6 mm."""
    case = free_sloshing_case(tmp_path, 7.5)
    rec = run_case(case, "mps", {"resolution": FREE_SLOSHING_SPACING}, runs_root=runs_root,
                   show_progress=False).record
    assert rec.complete
    centre = pd.read_csv(rec.path / "centre_of_mass.csv")
    free = centre[centre.t >= 0.8]
    fit = oscillation_period(free.t.to_numpy(), free.x_m.to_numpy(), band=(0.2, 1.0))
    expected = float(natural_periods(1.2, 0.12, 9.81, 1)[0])
    assert expected == pytest.approx(2.248, abs=1e-3)
    assert fit["explained"] > 0.9, fit
    assert 0.75 < fit["period"] / expected < 0.90, fit


# Martin & Moyce (1952) n^2 = 2 surge front, with its source: tests/published.py

@pytest.mark.validate
def test_dam_break_surge_front_follows_martin_and_moyce(runs_root, tmp_path):
    """Surge-front position (the foremost fluid particle) of the collapsing column within the band
    every solver is held to (MARTIN_MOYCE_FRONT_TOLERANCE, 20 %; the grid solvers' test says why) of
    Martin & Moyce's n^2 = 2 data up to T = 2.55 (Koshizuka & Oka's geometry, l0 = a / 40).

    a / 40 matters: before the quasi-compressibility the present scheme's pressure flipped between ~0
    and several times hydrostatic from step to step, which blew the column up at a / 30 and finer
    (Z = 3.54 at T = 2.00) while a / 20 looked fine."""
    a = DAM_BREAK_WIDTH
    path, times = write_dam_break_case(tmp_path / "dam.toml", end_time=0.26)
    case = load_case(path)
    rec = run_case(case, "mps", {"resolution": a / 40}, runs_root=runs_root, show_progress=False).record
    assert rec.complete
    z = np.array([dam_break_front(rec.path, t) / a for t in times])
    assert np.all(np.diff(z) > 0), z  # the front advances
    tolerance = MARTIN_MOYCE_FRONT_TOLERANCE * MARTIN_MOYCE_N2_2[:, 1]
    assert np.all(np.abs(z - MARTIN_MOYCE_N2_2[:, 1]) <= tolerance), (z.round(3), MARTIN_MOYCE_N2_2[:, 1], tolerance)
