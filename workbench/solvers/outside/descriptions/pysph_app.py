#!/usr/bin/env python3
"""PySPH as an outside solver of the workbench: a sloshing tank built from the workbench's JSON input.

    python pysph_app.py INPUT.json OUTPUT_FOLDER

It does not import the workbench: everything comes from the documented JSON input
(docs/outside-solvers.md) and everything goes out as the documented files, so it is run exactly like
any outside program, through the command adapter and its description ``pysph.toml`` beside it.

**The method** is PySPH's own (pypr/pysph 1.0b2): its ``WCSPHScheme`` (Tait equation of state,
continuity equation, Monaghan's artificial viscosity, optional delta-SPH, its predictor-corrector
integrator) or its ``EDACScheme`` (entropically damped artificial compressibility), chosen by the
``scheme`` setting; the scheme's parameters are settings. The walls are PySPH's fixed boundary
particles (``wall_layers`` layers of the same spacing outside the tank).

**In the tank frame.** The tank does not move; the fluid feels the body force of the JSON input,
per unit mass, added to the scheme's acceleration by one extra equation (:class:`TankFrameBodyForce`)
in the group of the scheme's momentum equation:

    f = (fx0, fy0)(t) + alpha(t) (sy, -sx) + omega(t)^2 (sx, sy) + 2 omega(t) (v, -u),   s = r - pivot

gravity and the pivot's acceleration, and for a roll the Euler, centrifugal and Coriolis terms. The
four time series are the JSON's, sampled at its rate and interpolated linearly in time inside the
compiled equation (so every stage of the integrator sees its own time).

**Probes.** The wall pressure at a probe is the Shepard average over the fluid particles within 2h of
the probe (Wendland C2 weights) of p_j + rho0 (f . n)(n . (r_probe - r_j)), n the wall's normal:
at a wall the normal acceleration of the fluid is zero, so the normal pressure gradient is rho0 f . n
and each particle's pressure is carried to the wall with it. A probe with no fluid within 2h reads 0
(dry). Rows are written at the first step at or after each probe sample time (the workbench
interpolates onto the sample times).

**Centre of mass** of the fluid particles (equal masses) at the same times: ``centre_of_mass.csv``.

**Free surface.** At each snapshot time the upper envelope of the fluid particles over columns one
spacing wide, from the leftmost to the rightmost particle, as one polyline
(``snapshots/surface_t{t:.4f}.csv``).

**Cost.** One serial (or OpenMP) Cython step per time step dt = courant h / c0, with c0 =
sound_speed_factor sqrt(2 g H) (H the highest water level) unless ``sound_speed`` is given. The first
run compiles PySPH's kernels for these equations (about 20 s, cached under ~/.pysph).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time

import numpy as np
from compyle.api import declare
from pysph.sph.equation import Equation


class TankFrameBodyForce(Equation):
    """The JSON's tank-frame body force (gravity, pivot acceleration, Euler, centrifugal, Coriolis)."""

    def __init__(self, dest, sources, rate, n, px, py):
        self.rate = rate
        self.nmax = n - 2.0
        self.px = px
        self.py = py
        super().__init__(dest, sources)

    def post_loop(self, d_idx, d_x, d_y, d_u, d_v, d_au, d_av, d_bffx, d_bffy, d_bfom, d_bfal, t):
        a = t * self.rate
        if a < 0.0:
            a = 0.0
        if a > self.nmax:
            a = self.nmax
        i = declare("int")
        i = int(a)
        w = a - i
        fx = (1.0 - w) * d_bffx[i] + w * d_bffx[i + 1]
        fy = (1.0 - w) * d_bffy[i] + w * d_bffy[i + 1]
        om = (1.0 - w) * d_bfom[i] + w * d_bfom[i + 1]
        al = (1.0 - w) * d_bfal[i] + w * d_bfal[i + 1]
        sx = d_x[d_idx] - self.px
        sy = d_y[d_idx] - self.py
        d_au[d_idx] += fx + al * sy + om * om * sx + 2.0 * om * d_v[d_idx]
        d_av[d_idx] += fy - al * sx + om * om * sy - 2.0 * om * d_u[d_idx]


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def tank_particles(job: dict, dx: float, layers: int):
    """(fluid x, y, wall x, y, spacing): a grid of one spacing, the walls outside the tank."""
    tank = job["case"]["tank"]
    L, H = tank["length"], tank["height"]
    nx = max(2, int(round(L / dx)))
    h_spacing = L / nx  # the spacing that fits the tank length exactly
    ny = max(2, int(round(H / h_spacing)))
    i = np.arange(-layers, nx + layers)
    j = np.arange(-layers, ny + layers)
    X, Y = np.meshgrid((i + 0.5) * h_spacing, (j + 0.5) * h_spacing * (H / (ny * h_spacing)), indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    inside = (X > 0) & (X < L) & (Y > 0) & (Y < H)
    water = np.zeros_like(inside)
    for box in job["case"]["water"]["boxes"]:
        water |= (X >= box["x"][0]) & (X <= box["x"][1]) & (Y >= box["y"][0]) & (Y <= box["y"][1])
    fluid = inside & water
    wall = ~inside
    return X[fluid], Y[fluid], X[wall], Y[wall], h_spacing


def hydrostatic_pressure(job: dict, x: np.ndarray, y: np.ndarray, rho0: float, g: float) -> np.ndarray:
    """rho0 g (top of the water column above the point - y), >= 0 (a box's top for box water)."""
    top = np.full_like(y, -np.inf)
    for box in job["case"]["water"]["boxes"]:
        over = (x >= box["x"][0] - 1e-12) & (x <= box["x"][1] + 1e-12)
        top = np.where(over, np.maximum(top, box["y"][1]), top)
    return rho0 * g * np.clip(np.where(np.isfinite(top), top - y, 0.0), 0.0, None)


class Probes:
    """Wall pressure at the probes from the fluid particles (see the module docstring)."""

    def __init__(self, job: dict, h: float, rho0: float):
        tank = job["case"]["tank"]
        self.names = [p["name"] for p in job["probes"]]
        self.points = np.array([[p["x"], p["y"]] for p in job["probes"]], dtype=float)
        normals = {"left": (-1.0, 0.0), "right": (1.0, 0.0), "bottom": (0.0, -1.0), "top": (0.0, 1.0)}
        self.normals = np.array([normals[p["wall"]] for p in job["probes"]], dtype=float)
        self.radius = 2.0 * h
        self.rho0 = rho0
        self.pivot = np.array(job["motion"]["pivot"], dtype=float)
        del tank

    def values(self, x, y, p, force_at) -> list[float]:
        out = []
        for point, n in zip(self.points, self.normals):
            dx, dy = point[0] - x, point[1] - y
            r = np.hypot(dx, dy)
            near = r < self.radius
            if not near.any():
                out.append(0.0)
                continue
            q = r[near] / self.radius
            w = (1.0 - q) ** 4 * (1.0 + 4.0 * q)  # Wendland C2
            fx, fy = force_at(x[near], y[near])
            fn = fx * n[0] + fy * n[1]
            dn = dx[near] * n[0] + dy[near] * n[1]
            out.append(float(np.sum(w * (p[near] + self.rho0 * fn * dn)) / np.sum(w)))
        return out


def surface_polyline(x: np.ndarray, y: np.ndarray, spacing: float) -> np.ndarray:
    """The upper envelope of the particles over columns one spacing wide, leftmost to rightmost particle."""
    if len(x) == 0:
        return np.zeros((0, 2))
    cols = np.floor(x / spacing).astype(int)
    order = np.lexsort((y, cols))
    last = np.r_[cols[order][1:] != cols[order][:-1], True]
    top = order[last]
    pts = np.column_stack([x[top], y[top]])
    left, right = int(np.argmin(x)), int(np.argmax(x))
    pts = np.vstack([[x[left], y[left]], pts, [x[right], y[right]]])
    return pts[np.argsort(pts[:, 0], kind="stable")]


def main(input_path: str, output: str) -> int:
    with open(input_path, encoding="utf-8") as fh:
        job = json.load(fh)
    s = job["settings"]
    case = job["case"]
    from pysph.base.kernels import CubicSpline, QuinticSpline, WendlandQuintic
    from pysph.base.utils import get_particle_array
    from pysph.solver.application import Application
    from pysph.sph.scheme import WCSPHScheme
    from pysph.sph.wc.edac import EDACScheme

    kernels = {"WendlandQuintic": WendlandQuintic, "CubicSpline": CubicSpline, "QuinticSpline": QuinticSpline}
    rho0 = case["fluid"]["density"]
    g = case["gravity"]
    motion = job["motion"]
    bf = motion["body_force"]
    rate = float(motion["sample_rate_hz"])
    n_rows = int(motion["count"])
    pivot = motion["pivot"]
    fx0, fy0 = np.asarray(bf["fx0"]), np.asarray(bf["fy0"])
    om, al = np.asarray(bf["omega"]), np.asarray(bf["alpha"])
    xf, yf, xw, yw, dx = tank_particles(job, float(s["resolution"]), int(s["wall_layers"]))
    h = s["hdx"] * dx
    level = max(b["y"][1] for b in case["water"]["boxes"])
    c0 = s["sound_speed"] if s["sound_speed"] > 0 else s["sound_speed_factor"] * math.sqrt(2.0 * g * level)
    dt = s["courant"] * h / c0
    end_time = float(job["end_time"])
    gamma = float(s["gamma"])
    scheme_name = s["scheme"]
    probe_interval = float(job["probe_interval"])
    snapshots = list(zip(job["snapshot_times"], job["output"]["snapshot_surface_files"]))

    def force_at(time_s):
        a = min(max(time_s * rate, 0.0), n_rows - 2.0)
        i = int(a)
        w = a - i
        lerp = lambda arr: (1.0 - w) * arr[i] + w * arr[i + 1]  # noqa: E731
        FX, FY, OM, AL = lerp(fx0), lerp(fy0), lerp(om), lerp(al)

        def at(x, y):  # without the Coriolis term (the wall-normal velocity is zero at the wall)
            sx, sy = x - pivot[0], y - pivot[1]
            return FX + AL * sy + OM * OM * sx, FY - AL * sx + OM * OM * sy

        return at

    probes = Probes(job, h, rho0)
    out_rows: list[list[float]] = []
    centre_rows: list[tuple[float, float, float]] = []
    state = {"next_sample": 0.0, "next_snap": 0, "last_print": 0.0, "steps": 0, "t_wall": time.perf_counter()}
    os.makedirs(os.path.join(output, "snapshots"), exist_ok=True)

    class SloshingTank(Application):
        def create_scheme(self):
            if scheme_name == "edac":
                return EDACScheme(["fluid"], ["wall"], dim=2, c0=c0, nu=float(s["viscosity"]), rho0=rho0, pb=0.0,
                                  h=h, alpha=float(s["alpha"]), clamp_p=bool(s["edac_clamp_pressure"]),
                                  edac_alpha=float(s["edac_alpha"]))
            return WCSPHScheme(["fluid"], ["wall"], dim=2, rho0=rho0, c0=c0, h0=h, hdx=float(s["hdx"]), gamma=gamma,
                               alpha=float(s["alpha"]), beta=float(s["beta"]), nu=float(s["viscosity"]),
                               hg_correction=True, delta_sph=bool(s["delta_sph"]), delta=float(s["delta"]),
                               tensile_correction=bool(s["tensile_correction"]))

        def configure_scheme(self):
            self.scheme.configure_solver(kernel=kernels[s["kernel"]](dim=2), dt=dt, tf=end_time,
                                         adaptive_timestep=False, pfreq=10**9)

        def create_equations(self):
            eqns = self.scheme.get_equations()
            target = None
            for group in eqns:
                for eq in group.equations:
                    if eq.dest == "fluid" and "Momentum" in type(eq).__name__:
                        target = group
            if target is None:
                raise RuntimeError("no momentum equation of the fluid found in the scheme's equations")
            target.equations.append(TankFrameBodyForce("fluid", None, rate, n_rows, pivot[0], pivot[1]))
            return eqns

        def create_particles(self):
            m = rho0 * dx * dx
            p_f = hydrostatic_pressure(job, xf, yf, rho0, g)
            p_w = hydrostatic_pressure(job, xw, yw, rho0, g)  # the walls beside and under the water too
            if scheme_name == "edac":
                fluid = get_particle_array(name="fluid", x=xf, y=yf, h=h, m=m, rho=rho0)
                wall = get_particle_array(name="wall", x=xw, y=yw, h=h, m=m, rho=rho0)
            else:
                B = rho0 * c0 * c0 / gamma
                fluid = get_particle_array(name="fluid", x=xf, y=yf, h=h, m=m,
                                           rho=rho0 * (p_f / B + 1.0) ** (1.0 / gamma))
                wall = get_particle_array(name="wall", x=xw, y=yw, h=h, m=m,
                                          rho=rho0 * (p_w / B + 1.0) ** (1.0 / gamma))
            self.scheme.setup_properties([fluid, wall])
            fluid.p[:] = p_f
            wall.p[:] = p_w
            for name, arr in (("bffx", fx0), ("bffy", fy0), ("bfom", om), ("bfal", al)):
                fluid.add_constant(name, arr)
            self.fluid = fluid
            return [fluid, wall]

        def _record(self, t):
            f = self.fluid
            x, y, p = f.get("x", "y", "p")
            out_rows.append([t] + probes.values(x, y, p, force_at(t)))
            centre_rows.append((t, float(np.mean(x)), float(np.mean(y))))  # equal masses

        def pre_step(self, solver):
            if not out_rows:
                self._record(0.0)
                state["next_sample"] = probe_interval

        def post_step(self, solver):
            t = solver.t
            state["steps"] += 1
            if t >= state["next_sample"] - 1e-9 * max(1.0, t):
                self._record(t)
                while state["next_sample"] <= t + 1e-9 * max(1.0, t):
                    state["next_sample"] += probe_interval
            while state["next_snap"] < len(snapshots) and t >= snapshots[state["next_snap"]][0] - 1e-9:
                ts, name = snapshots[state["next_snap"]]
                x, y = self.fluid.get("x", "y")
                line = surface_polyline(x, y, dx)
                with open(os.path.join(output, name), "w", newline="") as fh:
                    w = csv.writer(fh)
                    w.writerow(["t", "polyline", "x", "y"])
                    w.writerows([ts, 0, float(a), float(b)] for a, b in line)
                state["next_snap"] += 1
            now = time.perf_counter()
            if now - state["last_print"] > 2.0:
                state["last_print"] = now
                print(f"@progress t={t:.6f} steps={state['steps']} dt={dt:.3g}", flush=True)
            if not np.isfinite(self.fluid.p).all():
                raise FloatingPointError(f"non-finite pressure at t = {t:.6g} s")

    _log(f"pysph_app: {scheme_name}, {len(xf)} fluid and {len(xw)} wall particles, spacing {dx:.6g} m, h {h:.6g} m, "
         f"c0 {c0:.4g} m/s, dt {dt:.4g} s, {int(math.ceil(end_time / dt))} steps")
    app = SloshingTank(fname="sloshing", output_dir=os.path.join(output, "pysph_output"))
    argv = ["--disable-output", "-q"]
    threads = int(os.environ.get("OMP_NUM_THREADS", "1") or 1)
    if threads > 1:
        argv.append("--openmp")
    app.run(argv)
    if out_rows[-1][0] < job["last_sample_time"] - 1e-9:  # the last step ended short of the end (round-off)
        app._record(app.solver.t)
    # a snapshot at the very end (t = end time) that the last step reached within round-off
    with open(os.path.join(output, "probes.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t"] + probes.names)
        for row in out_rows:
            w.writerow([f"{row[0]:.9g}"] + [f"{v:.6f}" for v in row[1:]])
    with open(os.path.join(output, "centre_of_mass.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "x_m", "y_m"])
        w.writerows([f"{t:.9g}", f"{x:.9g}", f"{y:.9g}"] for t, x, y in centre_rows)
    wall = time.perf_counter() - state["t_wall"]
    _log(f"pysph_app: {state['steps']} steps in {wall:.1f} s wall ({len(xf) * state['steps'] / max(wall, 1e-9):.4g} "
         "fluid particle-steps/s, compilation included)")
    print(f"@result steps={state['steps']} fluid_particles={len(xf)} wall_particles={len(xw)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
