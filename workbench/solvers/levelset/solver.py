"""Grid level-set solver (``--solver levelset``): single-phase water, localized level set, ghost fluid.

The method of SURF in Zhang, Wan & Hino (2014), §1.5-1.7, on a Cartesian grid:

1. **Grid.** A uniform staggered (MAC) grid covers the tank in the tank frame (origin at the inner
   bottom-left corner); phi and p at cell centres, u and v on the faces (:mod:`.grid`).
2. **Momentum predictor** (:mod:`.flow`). u* = u^n + dt [-(u.grad)u + nu lap u + f], advection by
   HJ-WENO5 upwind differences and TVD-RK3, f the body force of the shared motion module (gravity
   and every fictitious term of a moving tank, Coriolis included), evaluated at t + dt/2.
3. **Projection** (:mod:`.pressure`). lap P = div u*/dt on the water cells, P = p/rho = 0 on
   phi = 0 by the ghost fluid method (sub-cell surface position in the matrix), dP/dn = 0 on the
   walls; AMG-preconditioned CG (pyamg), the hierarchy kept while it stays effective; then
   u^{n+1} = u* - dt grad P.
4. **Extension.** Face velocities with no water on either side are extended from the water layer by
   layer through the band (for the transport of phi and the advection stencils).
5. **Level set** (:mod:`.interface`). phi (signed distance, positive in water) is carried by the
   cut-off transport Eq. (18) with C(phi) Eq. (19) in the band |phi| <= gamma2 (Eq. (17)), WENO5 +
   TVD-RK3, then re-initialized by Eq. (23) with the smoothed sign Eq. (22) for ``reinit_steps``
   pseudo-time steps. Air pockets enclosed by water of at most ``air_pocket_fill_cells`` cells are
   filled (single phase: nothing holds a trapped bubble up, and its collapse makes spurious jets).
6. **Records.** Water area every step (``area.csv``), probe pressures extrapolated to the wall
   (:mod:`.probes`), snapshots of phi (VTU) and of the phi = 0 contour (shared surface format).

Walls are free-slip and impermeable; the level set meets them at 90 degrees (mirror condition),
so the contact line moves freely with the flow along the wall. Time step: advective CFL (default
0.5) combined with the viscous and gravity-wave limits of Kang, Fedkiw & Liu (2000).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd
from scipy import ndimage

from workbench.model.case import Case
from workbench.errors import InputError, SolverFailure
from workbench.model.motion import TankMotion
from workbench.rundir.directory import AREA_TABLE
from workbench.rundir.snapshots import write_cell_field, write_surface
from workbench.solvers.base import Solver, SolverResult, ensemble_member, saturating_count
from workbench.solvers.settings import SettingTable, choice, flag, integer, number, positive, resolution
from workbench.solvers.perturbation import SURFACE_FRACTION, SURFACE_MODES, surface_displacement, water_height
from .flow import BodyForce, add_forces, advect_velocity, extend_face_velocities, time_step, wet_faces
from .grid import MacGrid, centre_velocity
from .interface import (advance_levelset, area_correction_shift, localize, reinitialize, shift_band,
                        tube_cells, water_area, zero_contour)
from .pressure import PressureSolver, correct_velocity, divergence
from .probes import WallProbes

AREA_CORRECTIONS = ("none", "global")
#: a velocity this many times sqrt(g * tank height) means the run has blown up
BLOWUP_FACTOR = 50.0


def _per_second(cumulative: list) -> list:
    """Increments of a cumulative record taken at every whole simulated second."""
    out, last = [], 0
    for c in cumulative:
        out.append(round(c - last, 3) if isinstance(c, float) else c - last)
        last = c
    return out


class LevelSetState:
    """The fields of one run: velocities on the faces, phi and the kinematic pressure p / rho at the
    centres, and for each face its layer in the velocity extension (``u_layer``, ``v_layer``: 0 = a
    face with water beside it, k = extended k layers out, -1 = not reached)."""

    def __init__(self, grid: MacGrid, phi: np.ndarray):
        self.grid = grid
        self.phi = phi
        self.u = np.zeros((grid.nx + 1, grid.ny))
        self.v = np.zeros((grid.nx, grid.ny + 1))
        self.kinematic_pressure = np.zeros((grid.nx, grid.ny))
        self.u_layer = np.zeros((grid.nx + 1, grid.ny), dtype=np.int64)
        self.v_layer = np.zeros((grid.nx, grid.ny + 1), dtype=np.int64)


class LevelSetSolver(Solver):
    name = "levelset"
    version = "1"
    uses_threads = True
    plan_order = 40
    report_order = 30
    reference_rank = 30
    colour = "tab:green"
    description = ("in-house Cartesian-grid single-phase localized level set (Peng et al. 1999) with PDE "
                   "re-initialization and ghost-fluid free surface, projection method, pyamg")
    ensemble_perturbation = (f"the initial level-set function raised by a smooth random function of x (the first "
                             f"{SURFACE_MODES} cosine modes of the tank length, random amplitudes and phases from "
                             f"the seed): the free surface displaced by at most {SURFACE_FRACTION:g} of the water's "
                             "height")

    def perturbation(self, case: Case, settings: dict) -> str:
        a = SURFACE_FRACTION * water_height(case)
        return (f"{self.ensemble_perturbation}, i.e. at most {a * 1e3:.3g} mm "
                f"({a / settings['resolution']:.2%} of a cell)")
    settings = SettingTable(
        # 240 cells along the longer tank side by default (5 mm in a 1.2 m tank), 60 for quick
        resolution(lambda case, profile: round(max(case.tank.length, case.tank.height)
                                               / (60 if profile == "quick" else 240), 6),
                   "grid cell size (the tank sides are divided into whole cells as close to it as possible)",
                   default_text="the longer tank side / 240 (quick / 60)"),
        number("cfl", 0.5, "advective Courant number of the time step (combined with viscous and gravity-wave "
               "limits)", minimum=0.0, maximum=1.0, minimum_open=True),
        positive("max_dt", 0.01, "largest time step", "s"),
        positive("gamma1_cells", 3.0, "inner band half-width gamma1 of Eqs. (17)-(19) (< gamma2_cells)", "cells"),
        number("gamma2_cells", 6.0, "outer band half-width gamma2 of Eqs. (17)-(19)", "cells", minimum=2.0,
               maximum=20.0),
        integer("reinit_steps", {"default": 2, "quick": 1},
                "pseudo-time steps of the re-initialization Eq. (23) per physical step (0 = none)", minimum=0),
        number("reinit_cfl", 0.5, "pseudo-time step of Eq. (23) as a fraction of the cell size", minimum=0.0,
               maximum=0.7, minimum_open=True),
        flag("reinit_subcell_fix", True, "Russo & Smereka (2000) sub-cell fix next to the surface in Eq. (23) "
             "(keeps the surface in place)"),
        choice("area_correction", "global", AREA_CORRECTIONS, "global: after each step shift phi uniformly so that "
               "the water area is the initial one (the area added is recorded); none: no correction"),
        integer("air_pocket_fill_cells", 4, "air pockets enclosed by water (and walls) of at most this many cells "
                "are filled with water (0 = never); a single-phase model cannot hold a trapped bubble up, its "
                "collapse at p = 0 gives spurious jets", "cells", minimum=0),
        number("theta_min", 1e-3, "smallest sub-cell surface fraction theta in the ghost-fluid Poisson matrix",
               minimum=0.0, maximum=0.5, minimum_open=True, maximum_open=True),
        number("pressure_rtol", 1e-8, "relative residual tolerance of the pressure CG", minimum=0.0, maximum=1e-2,
               minimum_open=True, maximum_open=True),
        integer("amg_rebuild_after", 20, "rebuild the AMG hierarchy when the CG iterations beyond the count right "
                "after the last rebuild add up to this", minimum=0),
    )

    def check_settings(self, case: Case, s: dict) -> None:
        shortest = min(case.tank.length, case.tank.height)
        if s["resolution"] > shortest / 8:
            raise InputError(None, "--set resolution", f"{s['resolution']!r} m",
                             f"0 < resolution <= {shortest / 8:g} m (8 cells across the tank)")
        if not s["gamma1_cells"] < s["gamma2_cells"]:
            raise InputError(None, "--set gamma1_cells", f"gamma1 {s['gamma1_cells']!r}, gamma2 {s['gamma2_cells']!r}",
                             "0 < gamma1_cells < gamma2_cells")

    #: cells: ~370 bytes a cell measured (1.8 million cells 1 GB, 7.4 million 2.9 GB), so memory is
    #: not what binds; time is (a step of 7.4 million cells takes seconds, a 10 s sloshing run ~10^4 steps
    #: at that size). 4 million = 0.42 mm cells in case1's tank, 2 cm in a 40 m x 27 m one.
    max_elements = 4_000_000
    element_name = "cells"

    def element_count(self, case: Case, settings: dict) -> int:
        """The cells of MacGrid.over_tank at the resolution (at least 8 along each side)."""
        res = settings["resolution"]
        return (max(8, saturating_count(case.tank.length / res)) * max(8, saturating_count(case.tank.height / res)))

    def bench_settings(self, case: Case) -> list[tuple[str, dict]]:
        return [("default", {})]

    # ---- the run ---------------------------------------------------------------------------------

    def run(self, case: Case, settings: dict, run_dir, progress) -> SolverResult:
        return LevelSetRun(case, settings, run_dir, progress).execute()

    def prepare(self, case: Case, settings: dict) -> None:
        """Load the compiled kernels once per process, before the run's clock starts.

        numba loads each kernel from its on-disk cache at its first call, and the first call of all
        initialises numba's compiler context: about 1.1 s of CPU for the level set (measured:
        case1's first second cost 4.39 s CPU in a fresh process, 3.24 s in the next run of the same
        process), paid by every ``workbench run`` / ``workbench bench`` process, once by a validate
        plan. A run of a few steps of the same case on a 24-cell-wide grid, with the same settings,
        calls every kernel with the argument types of the real run (array types carry no shape);
        its results are thrown away. Anything it raises is left to the real run to meet.
        """
        global _KERNELS_LOADED
        if _KERNELS_LOADED:
            return
        import tempfile
        from dataclasses import replace
        from pathlib import Path

        from workbench.rundir.directory import RunDirectory

        _KERNELS_LOADED = True
        coarse = max(case.tank.length, case.tank.height) / 24.0
        end = 3 * float(settings["max_dt"]) if settings["max_dt"] > 0 else 0.03
        end = max(end, 3 * case.run.probe_interval)
        tiny = replace(case, run=replace(case.run, end_time=end, snapshot_times=(end,)))
        try:
            with tempfile.TemporaryDirectory(prefix="workbench-levelset-warm-") as tmp:
                run_dir = RunDirectory(Path(tmp), tiny)
                LevelSetRun(tiny, {**settings, "resolution": coarse}, run_dir, _Unseen()).execute()
        except Exception:  # noqa: BLE001 - a warm-up only; the real run reports its own errors
            pass


#: set by LevelSetSolver.prepare once this process has loaded the kernels
_KERNELS_LOADED = False


class _Unseen:
    """The warm-up run's progress: nothing is shown (the runner's progress belongs to the real run)."""

    def message(self, text: str) -> None:
        pass

    def update(self, t_sim: float, info: str = "") -> None:
        pass


class LevelSetRun:
    """One run of the level-set solver: set-up, the time loop, the records."""

    def __init__(self, case: Case, s: dict, run_dir, progress):
        self.case, self.s, self.run_dir, self.progress = case, s, run_dir, progress
        self.grid = grid = MacGrid.over_tank(case.tank.length, case.tank.height, s["resolution"])
        self.h = grid.h
        self.gamma1 = s["gamma1_cells"] * self.h
        self.gamma2 = s["gamma2_cells"] * self.h
        self.layers = int(math.ceil(s["gamma2_cells"])) + 2
        self.motion = TankMotion.from_case(case)
        self.force = BodyForce(self.motion, grid)
        self.probes = WallProbes(case, grid, self.motion)
        self.nu = case.fluid.kinematic_viscosity
        X, Y = grid.centres()
        phi = np.ascontiguousarray(case.water.signed_distance(X, Y), dtype=float)
        member, seed = ensemble_member(s)
        if member:  # an ensemble member: the initial surface moved by a negligible smooth random amount
            phi += surface_displacement(X, case.tank.length, SURFACE_FRACTION * water_height(case), seed)
        localize(phi, self.gamma2)
        self.state = LevelSetState(grid, phi)
        self.pressure = PressureSolver(grid.nx, grid.ny, grid.dx, grid.dy, s["pressure_rtol"],
                                       s["amg_rebuild_after"])
        self.area0 = water_area(phi, grid.dx, grid.dy)
        self.area_now = self.area0
        if self.area0 <= 0.0:
            raise InputError(case.path, "water", "no water cell on the level-set grid",
                             f"water boxes larger than the cell size {self.h:g} m")
        self.area_rows: list[tuple[float, float, float, float]] = [(0.0, self.area0, 0.0, 0.0)]
        self.total_shift = 0.0
        self.max_abs_shift = 0.0
        self.area_added = 0.0  # by the global correction, m^2 (gained minus lost)
        self.dts: list[float] = []
        self.max_div = 0.0
        self.max_speed = 0.0
        self.max_speed_at: dict = {}
        self.pockets_filled = 0
        self.pocket_area_filled = 0.0  # m^2
        self.second_marks: list[tuple[int, float, int]] = []  # (whole simulated second, wall s, steps)

    # ---- one step ----------------------------------------------------------------------------

    def project(self, us, vs, dt, t):
        st = self.state
        try:
            return self.pressure.solve(st.phi, us, vs, dt, self.s["theta_min"], st.kinematic_pressure)
        except RuntimeError as err:
            raise SolverFailure(str(err), time=t) from None

    def initial_pressure(self) -> None:
        """The pressure at t = 0 (fluid at rest relative to the tank): a projection of u* = f."""
        st = self.state
        fu, fv = self.force.faces(0.0, st.u, st.v)
        wu, wv = wet_faces(st.phi)
        us, vs = st.u.copy(), st.v.copy()
        add_forces(us, vs, st.u, st.v, fu, fv, wu, wv, 0.0, self.grid.dx, self.grid.dy, 1.0)
        st.kinematic_pressure, _ = self.project(us, vs, 1.0, 0.0)
        st.u_layer, st.v_layer = extend_face_velocities(st.u, st.v, st.phi, self.layers)

    def next_dt(self, t: float, stop: float) -> float:
        st, g = self.state, self.grid
        umax = float(np.abs(st.u).max())
        vmax = float(np.abs(st.v).max())
        w = float(abs(self.motion.angular_velocity(t))) if self.motion.rotates else 0.0
        dt = time_step(umax, vmax, self.force.max_magnitude(t), self.nu, g.dx, g.dy, self.s["cfl"],
                       self.s["max_dt"], w)
        remaining = stop - t
        if dt >= remaining - 1e-12:
            return remaining
        if dt > 0.5 * remaining:  # two even steps rather than one long and one sliver
            return 0.5 * remaining
        return dt

    def step(self, t: float, dt: float) -> int:
        st, g, s = self.state, self.grid, self.s
        us, vs = advect_velocity(st.u, st.v, st.u_layer, st.v_layer, g.dx, g.dy, dt)
        fu, fv = self.force.faces(t + 0.5 * dt, st.u, st.v)
        wu, wv = wet_faces(st.phi)
        add_forces(us, vs, st.u, st.v, fu, fv, wu, wv, self.nu, g.dx, g.dy, dt)
        st.kinematic_pressure, its = self.project(us, vs, dt, t)
        correct_velocity(us, vs, us, vs, st.kinematic_pressure, st.phi, g.dx, g.dy, dt, s["theta_min"])
        st.u, st.v = us, vs
        self.max_div = max(self.max_div, divergence(st.u, st.v, st.phi, g.dx, g.dy) * dt)
        st.u_layer, st.v_layer = extend_face_velocities(st.u, st.v, st.phi, self.layers)
        self.phi_of_pressure = st.phi.copy()  # the geometry the pressure was solved on (probes)
        uc, vc = centre_velocity(st.u, st.v)
        tube = tube_cells(st.phi, self.gamma2)
        advance_levelset(st.phi, np.ascontiguousarray(uc), np.ascontiguousarray(vc), dt, tube,
                         g.dx, g.dy, self.gamma1, self.gamma2)
        reinitialize(st.phi, tube, s["reinit_steps"], s["reinit_cfl"] * self.h, self.h, g.dx, g.dy,
                     self.gamma2, s["reinit_subcell_fix"])
        if s["air_pocket_fill_cells"] > 0:
            self.fill_air_pockets(s["air_pocket_fill_cells"])
        if s["area_correction"] == "global":
            before = water_area(st.phi, g.dx, g.dy)
            c = area_correction_shift(st.phi, self.area0, g.dx, g.dy, before)
            shift_band(st.phi, c, self.gamma2)
            self.area_now = water_area(st.phi, g.dx, g.dy)
            self.area_added += self.area_now - before
            self.total_shift += c
            self.max_abs_shift = max(self.max_abs_shift, abs(c))
        else:
            self.area_now = water_area(st.phi, g.dx, g.dy)
        return its

    def fill_air_pockets(self, max_cells: int) -> None:
        """Fill the small air pockets enclosed by water: air components (4-connected, phi <= 0) other
        than the largest (the ullage) with at most ``max_cells`` cells get phi = h / 2.

        With p = 0 in all air, nothing holds a trapped bubble up: it collapses, and its last cell
        closes with a ghost-fluid pressure jump over a sub-cell distance, a spurious jet of 2-4 times
        the flow speed on the faces around it (8.5 m/s beside a 1-cell pocket in case1 at 6.07 s, the
        flow there at 2 m/s) that throttles the time step. The area filled is on record.
        """
        phi, g = self.state.phi, self.grid
        air = phi <= 0.0
        labels, n = ndimage.label(air)
        if n < 2:
            return
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        sizes[0] = 0
        small = sizes <= max_cells
        small[int(np.argmax(sizes))] = False
        small[0] = False
        if not small.any():
            return
        cells = small[labels]
        before = water_area(phi, g.dx, g.dy)
        phi[cells] = 0.5 * self.h
        self.pockets_filled += int(small.sum())
        self.pocket_area_filled += water_area(phi, g.dx, g.dy) - before

    # ---- records -------------------------------------------------------------------------------

    def write_area(self) -> None:
        df = pd.DataFrame(self.area_rows, columns=["t", "area", "relative_change", "correction_cumulative"])
        self.run_dir.write_table(AREA_TABLE, df)

    def write_snapshot(self, t: float) -> None:
        st, g = self.state, self.grid
        write_surface(self.run_dir.snapshot_dir, t, zero_contour(st.phi, g))
        xs = np.arange(g.nx + 1) * g.dx
        ys = np.arange(g.ny + 1) * g.dy
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        points = np.column_stack([X.ravel(), Y.ravel()])
        i, j = np.meshgrid(np.arange(g.nx), np.arange(g.ny), indexing="ij")
        i, j = i.ravel(), j.ravel()
        n = g.ny + 1
        quads = np.column_stack([i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1])
        uc, vc = centre_velocity(st.u, st.v)
        wet = st.phi > 0.0
        vel = np.column_stack([np.where(wet, uc, 0.0).ravel(), np.where(wet, vc, 0.0).ravel()])
        pressure = self.case.fluid.density * np.where(wet, st.kinematic_pressure, 0.0)
        write_cell_field(self.run_dir.snapshot_dir, t, points, quads, pressure.ravel(), vel,
                         wet.ravel().astype(float), extra={"phi": st.phi.ravel().copy()})

    def check_health(self, t: float, step: int, area: float) -> None:
        st = self.state
        limit = BLOWUP_FACTOR * math.sqrt(self.case.gravity * self.case.tank.height)
        speed = max(float(np.abs(st.u).max()), float(np.abs(st.v).max()))
        if not (np.isfinite(speed) and np.all(np.isfinite(st.kinematic_pressure)) and np.all(np.isfinite(st.phi))):
            raise SolverFailure("non-finite velocity, pressure or level set", time=t, step=step)
        if speed > limit:
            raise SolverFailure(f"velocity {speed:.3g} m/s exceeds {limit:.3g} m/s: the run blew up", time=t, step=step)
        if abs(area / self.area0 - 1.0) > 0.5:
            raise SolverFailure(f"water area changed by {100 * (area / self.area0 - 1):+.1f} %", time=t, step=step)
        if speed > self.max_speed:
            self.max_speed = speed
            self.max_speed_at = self._fastest_face(t)

    def _fastest_face(self, t: float) -> dict:
        """Where the largest face speed sits: time, face, position, and phi / h of the two cells."""
        st, g = self.state, self.grid
        au, av = np.abs(st.u), np.abs(st.v)
        if au.max() >= av.max():
            i, j = np.unravel_index(int(au.argmax()), au.shape)
            x, y = i * g.dx, (j + 0.5) * g.dy
            cells = [(max(i - 1, 0), j), (min(i, g.nx - 1), j)]
            face = "u"
        else:
            i, j = np.unravel_index(int(av.argmax()), av.shape)
            x, y = (i + 0.5) * g.dx, j * g.dy
            cells = [(i, max(j - 1, 0)), (i, min(j, g.ny - 1))]
            face = "v"
        return {"t": round(t, 5), "face": face, "x_m": round(float(x), 4), "y_m": round(float(y), 4),
                "phi_cells_over_h": [round(float(st.phi[c]) / self.h, 2) for c in cells]}

    # ---- the loop ------------------------------------------------------------------------------

    def execute(self) -> SolverResult:
        case, st, g = self.case, self.state, self.grid
        end = case.run.end_time
        snapshots = sorted(s for s in case.run.snapshot_times if 0.0 <= s <= end + 1e-12)
        self.progress.message(f"level set: grid {g.nx} x {g.ny}, cell {g.dx * 1e3:.2f} x {g.dy * 1e3:.2f} mm")
        wall0 = time.perf_counter()
        t, step, its = 0.0, 0, 0
        try:
            self.initial_pressure()
            self.phi_of_pressure = st.phi.copy()
            self.run_dir.sampler.push(0.0, self.probes.values(st.kinematic_pressure, st.phi, st.u, st.v, 0.0))
            if snapshots and snapshots[0] <= 1e-12:
                self.write_snapshot(0.0)
                snapshots.pop(0)
            while t < end - 1e-12:
                stop = snapshots[0] if snapshots else end
                dt = self.next_dt(t, stop)
                if dt < 1e-8:
                    raise SolverFailure(f"time step {dt:.3g} s too small", time=t, step=step)
                its = self.step(t, dt)
                t = stop if abs(stop - t - dt) < 1e-12 else t + dt
                step += 1
                self.dts.append(dt)
                area = self.area_now  # after this step's correction
                self.area_rows.append((t, area, area / self.area0 - 1.0, self.area_added / self.area0))
                self.check_health(t, step, area)
                self.run_dir.sampler.push(t, self.probes.values(st.kinematic_pressure, self.phi_of_pressure, st.u, st.v, t))
                if t >= len(self.second_marks) + 1 - 1e-9:
                    self.second_marks.append((len(self.second_marks) + 1, time.perf_counter() - wall0, step))
                if snapshots and abs(t - snapshots[0]) < 1e-9:
                    self.write_snapshot(snapshots.pop(0))
                    self.write_area()
                self.progress.update(t, f"dt={dt:.2e} step={step} cg={its} area={area / self.area0 - 1:+.3%}")
        except SolverFailure as err:
            if err.step is None:
                err.step = step
            raise
        finally:
            self.write_area()
        return self.result(step, time.perf_counter() - wall0)

    def result(self, steps: int, wall: float) -> SolverResult:
        g, s = self.grid, self.s
        rel = np.array([r[2] for r in self.area_rows])
        dts = np.array(self.dts) if self.dts else np.zeros(1)
        ps = self.pressure
        details = {
            "grid": [g.nx, g.ny],
            "cell_m": [g.dx, g.dy],
            "scheme": {
                "momentum_advection": "non-conservative, HJ-WENO5 upwind, TVD-RK3",
                "viscosity": "explicit 5-point Laplacian",
                "pressure": "ghost fluid (Gibou et al. 2002), pyamg smoothed aggregation + CG, hierarchy reused",
                "levelset_transport": "Eq. (18) with cut-off Eq. (19), HJ-WENO5, TVD-RK3, band Eq. (17)",
                "reinitialization": "Eq. (23) with S_eps Eq. (22), eps = one cell, Godunov + HJ-WENO5, TVD-RK3"
                                    + (", Russo-Smereka sub-cell fix" if s["reinit_subcell_fix"] else ""),
                "walls": "free slip, no penetration; contact angle 90 degrees (mirror), contact line free",
            },
            "band_m": [self.gamma1, self.gamma2],
            "area_initial_m2": self.area0,
            "area_case_m2": self.case.water.area,
            "area_final_relative_change": float(rel[-1]),
            "area_max_abs_relative_change": float(np.abs(rel).max()),
            "area_correction": s["area_correction"],
            "area_correction_added_relative": self.area_added / self.area0,
            "area_uncorrected_final_relative_change": float(rel[-1]) - self.area_added / self.area0,
            "area_correction_total_shift_m": self.total_shift,
            "air_pockets_filled": self.pockets_filled,
            "air_pocket_area_filled_relative": self.pocket_area_filled / self.area0,
            "area_correction_max_shift_m": self.max_abs_shift,
            "dt_min_s": float(dts.min()),
            "dt_mean_s": float(dts.mean()),
            "dt_max_s": float(dts.max()),
            "max_speed_m_s": self.max_speed,
            "max_speed_where": self.max_speed_at,
            "max_divergence_dt": self.max_div,
            "pressure_solve": ps.stats.as_meta(),
            "solver_wall_s": round(wall, 3),
            # cost of each simulated second (wall s, steps): violent sloshing makes later seconds far
            # dearer than the first, so a projection from the first second is only a lower bound
            "wall_s_per_simulated_second": _per_second([m[1] for m in self.second_marks]),
            "steps_per_simulated_second": [int(n) for n in _per_second([m[2] for m in self.second_marks])],
        }
        return SolverResult(
            steps=steps,
            counts={"cells": g.n_cells, "nx": g.nx, "ny": g.ny, "amg_coarse_size": ps.coarse_size},
            resolution=self.h,
            details=details,
        )
