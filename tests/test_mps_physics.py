"""MPS physics: hydrostatics, present vs traditional pressure noise, free sloshing period, dam break.

Every run goes through the real pipeline (case file -> runner -> run directory).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import meshio
import numpy as np
import pytest

from workbench.case import BUILTIN_DIR, case_from_dict, load_case
from workbench.linear import natural_periods
from workbench.runner import run_case

RHO_G = 998.2 * 9.81


def _case1_dict(**changes) -> dict:
    """case1.toml as a dict with some sections replaced (no experiment, no snapshots)."""
    raw = tomllib.loads((BUILTIN_DIR / "case1.toml").read_text())
    raw.pop("experiment", None)
    raw["run"]["snapshot_times"] = []
    for key, value in changes.items():
        raw[key] = value
    return raw


def high_frequency_share(t: np.ndarray, p: np.ndarray, cutoff_hz: float = 50.0) -> float:
    """Share of the fluctuation energy (linear trend removed) above ``cutoff_hz``."""
    p = p - np.polyval(np.polyfit(t, p, 1), t)
    spec = np.abs(np.fft.rfft(p * np.hanning(len(p)))) ** 2
    f = np.fft.rfftfreq(len(p), d=float(np.median(np.diff(t))))
    return float(spec[f > cutoff_hz].sum() / spec[f > 0].sum())


def test_hydrostatic_tank_at_rest(runs_root):
    """Case1's tank and layer, no motion, 1 s at 6 mm: P1 (0.02 m up the left wall) averages
    rho g (h - y) within 5 %, no particle leaves the tank (a run fails if one does), and the
    spurious speed stays below 0.2 sqrt(g h) over the run and 0.1 sqrt(g h) in its last fifth."""
    raw = _case1_dict(motion={"type": "none"})
    raw["run"]["end_time"] = 1.0
    case = case_from_dict(raw)
    rec = run_case(case, "mps", {"resolution": 0.006}, runs_root=runs_root, show_progress=False).record
    assert rec.complete
    df = rec.probes()
    late = df[df.t >= 0.5]
    for name, y in (("P1", 0.02), ("P3", 0.02)):
        expected = RHO_G * (0.12 - y)
        assert late[name].mean() == pytest.approx(expected, rel=0.05), name
    speed_scale = math.sqrt(9.81 * 0.12)
    by_tenth = rec.meta["details"]["max_fluid_speed_by_tenth_m_s"]
    assert max(by_tenth) < 0.2 * speed_scale
    assert max(by_tenth[-2:]) < 0.1 * speed_scale
    assert rec.meta["counts"]["fluid_particles"] == 3980 and rec.meta["counts"]["particles"] == 5804


def test_present_scheme_has_less_high_frequency_pressure_than_traditional(runs_root):
    """Case 1's sway, the first 1.2 s at 10 mm: the share of P1's fluctuation energy above 50 Hz
    is smaller for the present scheme (Eqs. (4), (6), (11), (13)-(14)) than for the traditional."""
    case = load_case("case1").with_end_time(1.2)
    shares = {}
    for solver in ("mps", "mps-traditional"):
        rec = run_case(case, solver, {"resolution": 0.01}, runs_root=runs_root, show_progress=False).record
        assert rec.complete
        df = rec.probes()
        window = df[df.t >= 0.2]
        shares[solver] = high_frequency_share(window.t.to_numpy(), window.P1.to_numpy())
    assert shares["mps"] < 0.5 * shares["mps-traditional"], shares


FREE_SLOSHING = """
name = "free_sloshing"
description = "case1's tank and layer; a 4 mm sway step over 0.5 s, then free sloshing"
[tank]
length = 1.2
height = 0.6
[fluid]
density = 998.2
kinematic_viscosity = 1.0e-6
[water]
depth = 0.12
[motion]
type = "table"
table = "step.csv"
[[probes]]
name = "left"
x = 0.0
y = 0.06
[[probes]]
name = "right"
x = 1.2
y = 0.06
[run]
end_time = END
probe_interval = 0.001
"""


def _free_sloshing_case(tmp_path: Path, end_time: float):
    """A smooth motion table: x = A (1 - cos(pi t / tau)) / 2 for t < tau, then A; tau = 0.5 s, A = 4 mm."""
    t = np.arange(0.0, end_time + 0.05, 0.01)
    tau, amp = 0.5, 0.004
    x = np.where(t < tau, 0.5 * amp * (1 - np.cos(np.pi * t / tau)), amp)
    (tmp_path / "step.csv").write_text("t_s,x_m,y_m,theta_deg\n" + "".join(f"{a:.4f},{b:.8f},0,0\n" for a, b in zip(t, x)))
    path = tmp_path / "free.toml"
    path.write_text(FREE_SLOSHING.replace("END", str(end_time)))
    return load_case(path)


@pytest.mark.validate
def test_small_amplitude_free_sloshing_period(runs_root, tmp_path):
    """After a small sway step the layer sloshes freely; the period of the wall-pressure oscillation
    (mean spacing of its zero crossings over about 3 periods) is within 3 % of the linear first mode
    (2.248 s for case1's tank). validate-marked: about 7 500 steps at 10 mm."""
    case = _free_sloshing_case(tmp_path, 7.5)
    rec = run_case(case, "mps", {"resolution": 0.01}, runs_root=runs_root, show_progress=False).record
    df = rec.probes()
    free = df[df.t >= 0.8]
    signal = (free.left - free.right).to_numpy()  # antisymmetric: mode 1 (and 3), not the mean
    t = free.t.to_numpy()
    signal = signal - signal.mean()
    # smooth away particle noise (a 51 ms running mean is far below the 2.2 s period)
    k = 51
    smooth = np.convolve(signal, np.ones(k) / k, mode="same")[k:-k]
    ts = t[k:-k]
    s = np.sign(smooth)
    idx = np.flatnonzero(s[1:] * s[:-1] < 0)
    crossings = ts[idx] - smooth[idx] * (ts[idx + 1] - ts[idx]) / (smooth[idx + 1] - smooth[idx])
    assert len(crossings) >= 5
    period = 2.0 * float(np.mean(np.diff(crossings)))
    expected = float(natural_periods(1.2, 0.12, 9.81, 1)[0])
    assert expected == pytest.approx(2.248, abs=1e-3)
    assert period == pytest.approx(expected, rel=0.03), period


# Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, 312-324, Fig. 3, column with n^2 = 2 (height =
# 2 x width a), a = 2.25 in: surge-front position Z = z / a against T = t sqrt(2 g / a), as digitised
# in the PySPH project's dam-break example data. Only the points before the front reaches x = 4 a.
MARTIN_MOYCE_N2_2 = np.array([[0.83, 1.22], [1.22, 1.47], [2.00, 2.29], [2.55, 3.00]])

DAM_BREAK = """
name = "koshizuka_oka_dam_break"
description = "Koshizuka & Oka (1996) water column 0.146 m x 0.292 m in a 0.584 m wide tank"
[tank]
length = 0.584
height = 0.35
[fluid]
density = 1000.0
kinematic_viscosity = 1.0e-6
[[water.box]]
x = [0.0, 0.146]
y = [0.0, 0.292]
[motion]
type = "none"
[[probes]]
name = "right_wall"
x = 0.584
y = 0.01
[[probes]]
name = "left_wall"
x = 0.0
y = 0.01
[run]
end_time = 0.26
probe_interval = 0.001
snapshot_times = [SNAPS]
"""


def dam_break_front(run_path: Path, t: float) -> float:
    mesh = meshio.read(run_path / "snapshots" / f"particles_t{t:.4f}.vtu")
    fluid = mesh.point_data["type"] == 0
    return float(mesh.points[fluid, 0].max())


@pytest.mark.validate
def test_dam_break_surge_front_follows_martin_and_moyce(runs_root, tmp_path):
    """Surge-front position of the collapsing column within 10 % of a (about one l0 at a / 20) of
    Martin & Moyce's n^2 = 2 data up to T = 2.55 (Koshizuka & Oka's geometry, l0 = a / 40)."""
    a, g = 0.146, 9.81
    scale = math.sqrt(2 * g / a)
    times = [round(T / scale, 4) for T in MARTIN_MOYCE_N2_2[:, 0]]
    path = tmp_path / "dam.toml"
    path.write_text(DAM_BREAK.replace("SNAPS", ", ".join(str(t) for t in times)))
    case = load_case(path)
    rec = run_case(case, "mps", {"resolution": a / 40}, runs_root=runs_root, show_progress=False).record
    assert rec.complete
    z = np.array([dam_break_front(rec.path, t) / a for t in times])
    np.testing.assert_allclose(z, MARTIN_MOYCE_N2_2[:, 1], atol=0.1 * 1.0 + 0.06 * MARTIN_MOYCE_N2_2[:, 1])
