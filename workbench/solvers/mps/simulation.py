"""One MPS run: the particle state and the semi-implicit time step.

A step from t to t + dt (tank frame; walls at rest in it):

1. explicit part: u* = u + dt (nu <lap u> + f), r* = r + dt u*, with the viscous term by Eq. (8)
   at r and the body force f of :meth:`workbench.model.motion.TankMotion.body_force` at t + dt / 2
   (gravity, tank acceleration and, for rotating tanks, Euler, centrifugal and Coriolis with u);
2. collisions of particles closer than ``collision_distance`` l0 (optional), on u*, r*, before
   the pressure (Koshizuka's order), so that the PPE projects the velocities they leave;
3. at r*: number density n* (Eq. (7)), free-surface flags (scheme), PPE source (scheme), the
   matrix of Eq. (8) with the quasi-compressibility rho kappa / dt^2 (p - p^k) of Tanaka & Masunaga
   (2010) on its diagonal and right-hand side; solve for p (pyamg-preconditioned CG), clip p < 0 to 0;
4. correction: u = u* - dt / rho <grad p> (scheme gradient at r*), r = r* + dt (u - u*);
5. stabiliser (scheme; the enhanced scheme's particle shifting, none for the paper's schemes).

Before the first step :meth:`Simulation.initial_pressure` solves the PPE for the still fluid under
the body force (the hydrostatic pressure), so the first probe row (t = 0) is physical.

The time step is dt = min(dt_max, C l0 / max |u|), shortened to land on snapshot times and the
end time (never below half a normal step, since the Eq. (10) source scales with 1 / dt^2).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from workbench.model.case import Case
from workbench.errors import SolverFailure
from workbench.model.motion import TankMotion
from workbench.rundir.directory import ProbeSampler
from . import operators
from .kernels import laplacian_weights, lattice_constants
from .neighbours import VerletLists
from .output import write_snapshot
from workbench.solvers.base import ensemble_member
from workbench.solvers.perturbation import displaced_positions

from .particles import DUMMY, WALL, build_particles, full_tank_lattice as _full_fluid_lattice, wall_offset
from .ppe import PressureSolver
from .scheme import WATER_COMPRESSIBILITY, Fields, Parameters, Scheme, surface_flags

#: per-run table of the fluid's centre of mass at the probe times
CENTRE_OF_MASS = "centre_of_mass.csv"


@dataclass
class Timers:
    """Wall time per stage of the step (meta.json details.timers_s)."""

    seconds: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, t0: float) -> float:
        now = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - t0
        return now


class Simulation:
    def __init__(self, case: Case, settings: dict, scheme: Scheme):
        self.case, self.settings, self.scheme = case, settings, scheme
        l0 = float(settings["resolution"])
        self.l0 = l0
        self.motion = TankMotion.from_case(case)
        self.rho = case.fluid.density
        self.nu = case.fluid.kinematic_viscosity
        self.layout = settings.get("particle_layout", "wall_lines")
        self.particles = build_particles(case, l0, settings["wall_layers"], settings["dummy_layers"], self.layout)
        particles = self.particles
        self.n_fluid, self.n_rows, self.n_particles = particles.n_fluid, particles.n_rows, particles.n
        self.pos = particles.pos.copy()
        member, seed = ensemble_member(settings)
        if member:  # an ensemble member: the fluid lattice displaced by a negligible random amount
            self.pos[:self.n_fluid] = displaced_positions(self.pos[:self.n_fluid], l0, seed)
        self.vel = np.zeros_like(self.pos)
        self.kind = particles.kind
        self.p = np.zeros(self.n_particles)
        self.n_k = np.zeros(self.n_rows)
        self.n_previous = np.zeros(self.n_rows)  # n at the start of the previous step (ECS)
        self.dt_previous = 0.0
        self.n_star = np.zeros(self.n_rows)
        self.surface = np.zeros(self.n_rows, np.bool_)
        # sums at the temporary positions (operators.neighbourhood_sums), what the scheme reads
        self.surface_norm = np.zeros(self.n_rows)
        self.divergence = np.zeros(self.n_rows)
        self.density_rate = np.zeros(self.n_rows)
        self.wet = np.zeros(self.n_rows, np.bool_)
        self.viscous = np.zeros((self.n_fluid, 2))
        self.collision_dv = np.zeros((self.n_fluid, 2))
        self.speeds = np.zeros(self.n_fluid)  # |u| of the fluid particles (choose_dt)
        self.pair_weights = np.empty(0)  # the Laplacian weight of each list entry (one_list: the PPE matrix)
        kernel = scheme.kernel_code
        self.laplacian = scheme.laplacian_code  # Eq. (8) or the HL of Khayyer & Gotoh (2010)
        self.lattice = lattice_constants(l0, settings["re_number_density"], settings["re_laplacian"], kernel,
                                         self.laplacian)
        # the wall-normal axis of every wall and dummy particle (set-up): the smooth walls of the paper
        # schemes' gradient and the enhanced scheme's flat wall for the shift use the same one
        flat_wall_shift = settings.get("shifting_walls", "full") == "normal"
        axes = (operators.smooth_wall_axes(self.pos, self.kind, case.tank.length, case.tank.height, 1e-6 * l0)
                if settings["smooth_walls"] or flat_wall_shift else None)
        self.params = Parameters(
            lattice=self.lattice, kernel=kernel, rho=self.rho, gamma=settings["gamma"], beta=settings["beta"],
            alpha=settings["alpha"], surface_low=settings["surface_n_low"], surface_high=settings["surface_n_high"],
            gradient_min_reference=settings["gradient_reference"] == "min",
            density_relaxation=settings["density_source_relaxation"],
            dummy_in_gradient=settings["dummy_pressure"] == "extrapolated",
            wall_axis=axes if settings["smooth_walls"] else None,
            error_compensation=bool(settings.get("error_compensation", True)),
            correction_min_eigenvalue=float(settings.get("correction_min_eigenvalue", 0.2)),
            shifting_coefficient=float(settings.get("shifting_coefficient", 0.0)),
            shifting_speed_floor=float(settings.get("shifting_speed_floor", 0.0))
            * math.sqrt(case.gravity * l0),
            shifting_max_diffusion=float(settings.get("shifting_max_diffusion", 0.2)),
            walls_above_water_dry=bool(settings.get("walls_above_water_dry", False)),
            shifting_wall_axis=axes if flat_wall_shift else np.zeros(len(self.kind), np.int8))
        margin = (settings["wall_layers"] + settings["dummy_layers"] + 1) * l0
        length, height = case.tank.length, case.tank.height
        #: the Laplacian's radius is the number density's (the enhanced scheme): the two lists are one
        self.one_list = self.lattice.re_laplacian == self.lattice.re_density
        self.lists = VerletLists((-margin, -margin, length + margin, height + margin), self.n_rows, self.n_fluid,
                                 self.lattice.re_density, self.lattice.re_laplacian, settings["neighbour_skin"] * l0)
        self.ppe = PressureSolver(settings["ppe_tolerance"], settings["ppe_max_iterations"],
                                  settings["amg_rebuild_every"], settings["amg_rebuild_iterations"],
                                  settings["amg_method"], settings["amg_rebuild_excess"])
        # a Dirichlet row's diagonal: that of a full interior row (scales the row like its neighbours)
        self.surface_diag = self.lattice.laplacian_coefficient * self.lattice.laplacian_weight_sum
        # enhanced scheme: the air side of a row's Laplacian stencil as neighbours at p = 0
        self.full_occupancy = self._full_tank_occupancy() if settings.get("ppe_air_neighbours", False) else None
        self.probe_members = self._probe_members(settings["probe_radius"] * l0)
        self.probe_shift = self._probe_normal_shifts() if wall_offset(self.layout, l0) > 0.0 else None
        # every probe's members in turn, for one pass over them all (probe_values)
        self.probe_flat = (np.concatenate(self.probe_members) if self.probe_members else np.zeros(0, np.int64))
        self.probe_sizes = np.array([len(m) for m in self.probe_members], dtype=float)
        self.probe_starts = np.concatenate([[0], np.cumsum([len(m) for m in self.probe_members])[:-1]]).astype(np.int64)
        self.dummy_idx, self.dummy_wall = self._dummy_to_wall()
        self.timers = Timers()
        # bounds beyond which a fluid particle has left the tank (half a spacing behind the wall row)
        behind = wall_offset(self.layout, l0) + 0.5 * l0
        self.bounds = (-behind, -behind, length + behind, height + behind)
        #: surface rows at rho (l0 / 2) max(0, -f . n) instead of 0 (setting surface_pressure)
        self.surface_offset = settings.get("surface_pressure", "zero") == "half_spacing"
        self.surface_normal = np.zeros((self.n_fluid, 2))
        self.surface_vector = np.zeros((self.n_rows, 2))  # Eq. (13)'s sum, kept by neighbourhood_sums
        self.p_surface = np.zeros(self.n_rows)
        self.step_force: np.ndarray | None = None  # the explicit step's body force (explicit_step)
        self.dt_history: list[float] = []
        self.collisions = 0
        self.max_speed_seen = 0.0
        self.max_pressure_accel = 0.0
        self.max_shift = 0.0
        #: max fluid speed in each tenth of the run (spurious-speed diagnostics)
        self.speed_window = case.run.end_time / 10.0
        self.speed_by_window = [0.0] * 10
        self.p90_by_window = [0.0] * 10

    # ---- set-up ---------------------------------------------------------------------------------

    def _probe_members(self, radius: float) -> list[np.ndarray]:
        """Wall particles within ``radius`` of each probe (the nearest one if none is that close)."""
        walls = np.flatnonzero(self.kind == WALL)
        members = []
        for probe in self.case.probes:
            distance = np.hypot(self.pos[walls, 0] - probe.x, self.pos[walls, 1] - probe.y)
            inside = walls[distance <= radius * (1 + 1e-9)]
            members.append(inside if len(inside) else walls[[int(np.argmin(distance))]])
        return members

    def _dummy_to_wall(self) -> tuple[np.ndarray, np.ndarray]:
        """Each dummy particle and the wall particle nearest to it (both fixed in the tank frame)."""
        walls = np.flatnonzero(self.kind == WALL)
        dummies = np.flatnonzero(self.kind == DUMMY)
        if len(dummies) == 0:
            return dummies, dummies
        _, nearest = cKDTree(self.pos[walls]).query(self.pos[dummies])
        return dummies, walls[nearest]

    def dummy_pressure(self, t: float) -> None:
        """p_dummy = p_wall + rho f . (r_dummy - r_wall): the hydrostatic extrapolation of its wall
        particle's pressure under the body force f (zero behind a dry, i.e. surface, wall particle)."""
        if len(self.dummy_idx) == 0 or not self.params.dummy_in_gradient:
            return
        walls = self.dummy_wall
        if self.motion.rotates:
            force = self.motion.body_force(self.pos[walls], t)
        else:
            force = self.motion.uniform_body_force(t)[None, :]
        operators.extrapolate_dummy_pressure(self.pos, self.p, self.surface, self.dummy_idx, walls,
                                             np.ascontiguousarray(force, dtype=float), self.rho)

    def _full_tank_occupancy(self) -> np.ndarray:
        """Per row, the Laplacian-radius weight sum of a full tank: n0 of the Laplacian for fluid rows,
        and for wall rows the sum over the walls, the dummies and the fluid lattice filling the whole
        tank (what ``ppe_matrix`` compares the particles actually there with)."""
        occupancy = np.full(self.n_rows, self.lattice.laplacian_weight_sum)
        walls = np.flatnonzero(self.kind == WALL)
        lattice = _full_fluid_lattice(self.case, self.l0, self.layout)
        solid = self.pos[self.kind != 0]
        others = np.vstack([lattice, solid])
        tree = cKDTree(others)
        radius = self.lattice.re_laplacian
        for i in walls:
            near = tree.query_ball_point(self.pos[i], radius)
            r = np.hypot(*(others[near] - self.pos[i]).T)
            occupancy[i] = float((laplacian_weights(r, radius, self.params.kernel, self.laplacian) * (r > 0.0)).sum())
        return occupancy

    def initial_water(self) -> dict:
        """The water the particles stand for (each an l0 x l0 cell) against the case's: a lattice
        holds whole rows and columns, so a depth that is not a multiple of l0 is rounded (down on
        the paper's layout: the rows l0, 2 l0, ... <= h; to the nearest row on the midway layout),
        and the paper's layout also leaves l0 of the tank's length dry. On spheric10 (93 mm) at the
        quick 12 mm that is 7 rows, 84 mm: a shallower layer whose waves are slower."""
        area = float(self.n_fluid) * self.l0 * self.l0
        case_area = float(self.case.water.area)
        error = 100.0 * (area / case_area - 1.0) if case_area > 0 else float("nan")
        return {"particle_area_m2": round(area, 8), "case_area_m2": round(case_area, 8),
                "error_pct": round(error, 3), "layout": self.layout}

    def _probe_normal_shifts(self) -> np.ndarray:
        """From each probe's member wall particles (all probes' members in turn) to the wall surface
        along the wall's normal: the midway layout's wall particles sit half a spacing behind it
        (:func:`probe_values`)."""
        from workbench.model.case import wall_normal

        shifts = []
        for probe, members in zip(self.case.probes, self.probe_members):
            normal = np.array(wall_normal(probe.wall))
            d = (np.array([probe.x, probe.y])[None, :] - self.pos[members]) @ normal
            shifts.append(d[:, None] * normal[None, :])
        return np.vstack(shifts) if shifts else np.zeros((0, 2))

    def probe_values(self, t: float = 0.0) -> np.ndarray:
        """The mean pressure of each probe's wall particles. On the midway layout each wet one's
        pressure is carried to the wall surface first, p + rho f . d with d its wall-normal distance to
        it: at a rigid flat wall the normal velocity vanishes, so dp/dn = rho f . n exactly (f the body
        force of the tank frame); the paper's layout has its wall particles on the wall itself."""
        if self.probe_shift is None or not self.probe_members:
            return np.array([self.p[m].mean() for m in self.probe_members])
        members = self.probe_flat
        p = self.p[members]
        if self.motion.rotates:
            force = self.motion.body_force(self.pos[members], t, velocity=np.zeros((len(members), 2)))
        elif self.step_force is not None:  # the last step's (at its middle): a correction of O(dt) less
            force = self.step_force
        else:
            force = self.motion.uniform_body_force(t)[None, :]
        carried = np.where(p > 0.0, np.maximum(p + self.rho * (force * self.probe_shift).sum(axis=1), 0.0), 0.0)
        return np.add.reduceat(carried, self.probe_starts) / self.probe_sizes

    # ---- the step -------------------------------------------------------------------------------

    def body_force(self, t: float) -> np.ndarray:
        if self.motion.rotates:
            return self.motion.body_force(self.pos[: self.n_fluid], t, velocity=self.vel[: self.n_fluid])
        return self.motion.uniform_body_force(t)[None, :]

    def explicit_step(self, t: float, dt: float) -> None:
        lattice, lists = self.lattice, self.lists
        self.n_previous, self.n_k = self.n_k, self.n_previous  # keep n^(k-1) for the ECS source
        force = np.ascontiguousarray(self.body_force(t + 0.5 * dt), dtype=float)
        self.step_force = force  # also the half-spacing surface values' body force
        if self.nu > 0.0 and self.one_list:  # n^k and the viscous term in one pass over the one list
            operators.number_density_and_laplacian_of_vector(
                self.pos, self.vel, lists.short_start, lists.short_nbr, self.n_rows, self.n_fluid, lattice.re_density,
                lattice.re_laplacian, self.params.kernel, lattice.laplacian_coefficient, self.n_k, self.viscous,
                self.laplacian)  # Eq. (7); Eq. (8) or HL
        elif self.nu > 0.0:
            operators.number_density(self.pos, lists.short_start, lists.short_nbr, self.n_rows, lattice.re_density,
                                     self.params.kernel, self.n_k)
            operators.laplacian_of_vector(self.pos, self.vel, lists.long_start, lists.long_nbr, self.n_fluid,
                                          lattice.re_laplacian, self.params.kernel, lattice.laplacian_coefficient,
                                          self.viscous, self.laplacian)  # Eq. (8) or HL
        else:
            operators.number_density(self.pos, lists.short_start, lists.short_nbr, self.n_rows, lattice.re_density,
                                     self.params.kernel, self.n_k)
        operators.explicit_update(self.pos, self.vel, self.n_fluid, force, self.viscous, self.nu, dt)

    def fields(self, velocity: np.ndarray) -> Fields:
        lists = self.lists
        return Fields(self.pos, velocity, self.kind, self.n_fluid, self.n_rows, lists.short_start, lists.short_nbr,
                      self.n_star, self.n_k, self.n_previous, self.dt_previous)

    def fields_with_sums(self, velocity: np.ndarray) -> Fields:
        """Fields at the current positions with n*, |F|, <div u>, Dn/Dt (what the scheme uses) and the
        wet-wall flags made in one pass over the short list."""
        lists, lattice, scheme = self.lists, self.lattice, self.scheme
        with_surface = scheme.surface == "asymmetry"
        with_divergence = scheme.source == "mixed"
        with_rate = scheme.source == "hs_ecs"
        pair_weights = None
        if self.one_list:  # keep the Laplacian's pair weights for the PPE matrix (ppe_matrix_from_weights)
            if self.pair_weights.shape[0] != lists.short_nbr.shape[0]:
                self.pair_weights = np.empty(lists.short_nbr.shape[0])
            pair_weights = self.pair_weights
        operators.neighbourhood_sums(self.pos, velocity, self.kind, lists.short_start, lists.short_nbr, self.n_rows,
                                     lattice.re_density, self.params.kernel, lattice.n0, with_surface,
                                     with_divergence, with_rate, self.n_star, self.surface_norm, self.divergence,
                                     self.density_rate, self.wet, pair_weights, lattice.re_laplacian, self.laplacian,
                                     self.surface_vector if self.surface_offset and with_surface else None)
        fields = self.fields(velocity)
        fields.surface_norm = self.surface_norm if with_surface else None
        fields.divergence = self.divergence if with_divergence else None
        fields.density_rate = self.density_rate if with_rate else None
        fields.wet = self.wet
        return fields

    def initial_pressure(self, t: float) -> int:
        """The pressure at the start (fluid at rest): the PPE (8) whose source is the divergence of the
        body-force velocity, A p = -rho <div f> (f at the fluid particles, 0 at the walls), i.e. the
        pressure that would stop the body force from accelerating the still fluid into the walls.

        This is the source of Eq. (11) with gamma = 0 for the velocity u* = dt f that one explicit step
        from rest gives (dt cancels), so it serves every scheme; for still water under gravity it is the
        hydrostatic pressure rho g (h - y) in the discrete form of the step's own operators. It gives
        the first probe row (t = 0) and the first warm start of the iterative solver; the steps solve
        their own PPE as before.
        """
        lattice, lists = self.lattice, self.lists
        lists.update(self.pos)
        operators.number_density(self.pos, lists.short_start, lists.short_nbr, self.n_rows, lattice.re_density,
                                 self.params.kernel, self.n_star)
        self.n_k[:] = self.n_star
        rest = np.zeros_like(self.vel)
        if self.motion.rotates:
            rest[: self.n_fluid] = self.motion.body_force(self.pos[: self.n_fluid], t, velocity=rest[: self.n_fluid])
        else:
            rest[: self.n_fluid] = self.motion.uniform_body_force(t)[None, :]
        self.surface = surface_flags(self.scheme, self.fields(rest), self.params)
        divergence = np.zeros(self.n_rows)
        operators.velocity_divergence(self.pos, rest, lists.short_start, lists.short_nbr, self.n_rows,
                                      lattice.re_density, self.params.kernel, lattice.n0, divergence)
        b = np.where(self.surface, 0.0, -self.rho * divergence)
        if self.surface_offset:
            self._surface_values(np.ascontiguousarray(self.body_force(t), dtype=float), b)
        # incompressible: the quasi-compressibility (kappa ~ 1e-7 / Pa) would lower this pressure by
        # ~40 % in one solve; water's own kappa only keeps A regular
        dt = self.settings["dt_max"]
        matrix = operators.ppe_matrix(self.pos, self.kind, self.surface, lists.long_start, lists.long_nbr,
                                      self.n_rows, lattice.re_laplacian, self.params.kernel,
                                      lattice.laplacian_coefficient, self.rho * WATER_COMPRESSIBILITY / dt**2,
                                      self.surface_diag, self.full_occupancy, self.laplacian)
        p, ok = self.ppe.solve(matrix, b, self.p[: self.n_rows])
        self._accept_pressure(p, ok, t, 0, "initial pressure equation")
        return self.ppe.stats.last_iterations

    def _surface_values(self, force: np.ndarray, b: np.ndarray, from_sums: bool = False) -> None:
        """The surface rows' Dirichlet values p_s = rho (l0 / 2) max(0, -f . n) into b: on their own
        rows (the diagonal is surface_diag) and moved to the right-hand side of their neighbours'.
        ``force``: the body force of the step (the explicit step's, at mid-step)."""
        lattice, lists = self.lattice, self.lists
        if from_sums:  # the step: what fields_with_sums kept at these positions
            operators.surface_dirichlet_values_from_sums(
                self.surface_vector, self.kind, self.surface, lists.short_start, lists.short_nbr, self.n_fluid,
                self.n_rows, self.pair_weights, lattice.laplacian_coefficient, self.surface_diag, self.rho,
                0.5 * self.l0, force, self.p_surface, b)
            return
        operators.surface_dirichlet_values(
            self.pos, self.kind, self.surface, lists.short_start, lists.short_nbr, lists.long_start,
            lists.long_nbr, self.n_fluid, self.n_rows, lattice.re_density, lattice.re_laplacian, self.params.kernel,
            self.laplacian, lattice.laplacian_coefficient, self.surface_diag, self.rho, 0.5 * self.l0, force,
            self.surface_normal, self.p_surface, b)

    def _accept_pressure(self, p: np.ndarray, ok: bool, t: float, step: int, what: str) -> None:
        """A solve's pressure becomes the state: fail if it did not converge, clip p < 0 (setting),
        then the dummy particles' extrapolated pressure."""
        if not ok:
            raise SolverFailure(f"{what} did not converge to {self.settings['ppe_tolerance']:g} in "
                                f"{self.settings['ppe_max_iterations']} iterations ({self.n_rows} unknowns)",
                                time=t, step=step)
        if self.settings["clip_negative_pressure"]:
            np.maximum(p, 0.0, out=p)
        self.p[: self.n_rows] = p
        self.dummy_pressure(t)

    def pressure_step(self, dt: float, t: float, step: int) -> int:
        lattice, lists, timers = self.lattice, self.lists, self.timers
        t0 = time.perf_counter()
        fields = self.fields_with_sums(self.vel)
        self.surface = surface_flags(self.scheme, fields, self.params)
        fields.surface = self.surface
        t0 = timers.add("density_and_surface", t0)
        b = self.scheme.ppe_source(fields, self.surface, dt, self.params)
        compressibility = self.rho * self.settings["compressibility"] / dt**2
        operators.quasi_compressibility_source(self.p[: self.n_rows], compressibility, self.surface, b)
        if self.surface_offset:
            force = self.step_force if self.step_force is not None else self.body_force(t)
            self._surface_values(np.ascontiguousarray(force, dtype=float), b,
                                 from_sums=self.one_list and self.scheme.surface == "asymmetry")
        t0 = timers.add("ppe_source", t0)
        if self.one_list:  # the pair weights of fields_with_sums, at these positions
            matrix = operators.ppe_matrix_from_weights(self.kind, self.surface, lists.short_start, lists.short_nbr,
                                                       self.n_rows, self.pair_weights, lattice.laplacian_coefficient,
                                                       compressibility, self.surface_diag, self.full_occupancy)
        else:
            matrix = operators.ppe_matrix(self.pos, self.kind, self.surface, lists.long_start, lists.long_nbr,
                                          self.n_rows, lattice.re_laplacian, self.params.kernel,
                                          lattice.laplacian_coefficient, compressibility, self.surface_diag,
                                          self.full_occupancy, self.laplacian)
        t0 = timers.add("ppe_assembly", t0)
        p, ok = self.ppe.solve(matrix, b, self.p[: self.n_rows])
        t0 = timers.add("ppe_solve", t0)
        self._accept_pressure(p, ok, t, step, "pressure equation")
        gradient = self.scheme.pressure_gradient(fields, self.p, self.params)
        self.max_pressure_accel = float(operators.pressure_correction(self.pos, self.vel, gradient, self.n_fluid,
                                                                      dt, self.rho))
        timers.add("gradient_and_correction", t0)
        return self.ppe.stats.last_iterations

    def stabiliser_step(self, dt: float) -> None:
        """The scheme's stabiliser (particle shifting) at the corrected positions; nothing for the
        paper's schemes."""
        if self.scheme.stabiliser == "none":
            return
        t0 = time.perf_counter()
        self.lists.update(self.pos)  # the correction moved the particles after the last check
        shift = self.scheme.stabilise(self.fields(self.vel), self.surface, dt, self.params)
        if shift is not None and len(shift):
            self.pos[: self.n_fluid] += shift
            self.max_shift = max(self.max_shift, float(np.sqrt((shift**2).sum(axis=1).max())))
        self.timers.add("stabiliser", t0)

    def collision_step(self, dt: float) -> None:
        lists = self.lists
        hits = operators.collision_velocity_change(self.pos, self.vel, self.kind, lists.short_start, lists.short_nbr,
                                                   self.n_fluid, self.settings["collision_distance"] * self.l0,
                                                   self.settings["collision_restitution"], self.collision_dv)
        if hits:
            self.vel[: self.n_fluid] += self.collision_dv
            self.pos[: self.n_fluid] += dt * self.collision_dv
            self.collisions += int(hits)

    def check(self, t: float, step: int) -> None:
        fluid = self.pos[: self.n_fluid]
        bad, bad_pressure, out, i = operators.state_problems(self.pos, self.vel, self.p, self.n_fluid, *self.bounds)
        if bad or bad_pressure:
            raise SolverFailure(f"non-finite particle state ({bad} of {self.n_fluid} fluid particles)", time=t,
                                step=step)
        if out:
            raise SolverFailure(f"{out} fluid particle(s) left the tank (first: #{i} at "
                                f"({fluid[i, 0]:.4g}, {fluid[i, 1]:.4g}) m)", time=t, step=step)

    def choose_dt(self, t: float, next_event: float) -> float:
        settings = self.settings
        speed = self.speeds
        umax = float(operators.fluid_speeds(self.vel, self.n_fluid, speed)) if self.n_fluid else 0.0
        self.max_speed_seen = max(self.max_speed_seen, umax)
        window = min(int(t / self.speed_window), len(self.speed_by_window) - 1)
        self.speed_by_window[window] = max(self.speed_by_window[window], umax)
        if self.n_fluid:  # the bulk: 90th percentile of the fluid speed
            k = int(0.9 * (self.n_fluid - 1))
            p90 = float(np.partition(speed, k)[k])
            self.p90_by_window[window] = max(self.p90_by_window[window], p90)
        dt = settings["dt_max"]
        if umax > 0.0:
            dt = min(dt, settings["courant"] * self.l0 / umax)
        if settings["acceleration_number"] > 0.0 and self.max_pressure_accel > 0.0:
            # a particle pushed by the last step's pressure acceleration a moves at most
            # ~ acceleration_number^2 l0 / 2 per step from rest
            dt = min(dt, settings["acceleration_number"] * math.sqrt(self.l0 / self.max_pressure_accel))
        left = next_event - t
        if left <= dt * (1 + 1e-9):
            dt = left
        elif left < 2.0 * dt:
            dt = 0.5 * left
        return dt

    def advance(self, t: float, dt: float, step: int) -> int:
        """One step from t to t + dt (``step`` is the number of the step being made); returns the PPE
        iteration count."""
        timers = self.timers
        t0 = time.perf_counter()
        self.lists.update(self.pos)
        t0 = timers.add("neighbours", t0)
        self.explicit_step(t, dt)
        t0 = timers.add("explicit", t0)
        self.lists.update(self.pos)
        t0 = timers.add("neighbours", t0)
        if self.settings["collision"]:
            self.collision_step(dt)
            timers.add("collisions", t0)
        iterations = self.pressure_step(dt, t + dt, step)
        self.stabiliser_step(dt)
        self.dt_previous = dt
        return iterations

    # ---- the run --------------------------------------------------------------------------------

    def fluid_centre_of_mass(self) -> np.ndarray:
        """Mean position of the fluid particles (tank frame): a smooth record of the sloshing
        (mode 1 moves it sideways), free of the particle noise of the wall pressures."""
        return self.pos[: self.n_fluid].mean(axis=0) if self.n_fluid else np.full(2, np.nan)

    def snapshot(self, run_dir, t: float) -> None:
        surface = np.zeros(self.n_particles, np.int8)
        surface[: self.n_rows] = self.surface
        write_snapshot(run_dir.snapshot_dir, t, self.pos, self.vel, self.p, self.kind, surface, self.n_fluid,
                       self.case.tank.length, self.case.tank.height, self.l0,
                       0.5 * self.l0 - wall_offset(self.layout, self.l0))

    def run(self, run_dir, progress) -> dict:
        case = self.case
        end = case.run.end_time
        events = sorted({float(s) for s in case.run.snapshot_times} | {end})
        pending_snapshots = sorted(float(s) for s in case.run.snapshot_times)
        t, step = 0.0, 0
        self.initial_pressure(0.0)
        run_dir.sampler.push(0.0, self.probe_values(0.0))
        centre = ProbeSampler(case.run.sample_times, ["x_m", "y_m"])
        centre.push(0.0, self.fluid_centre_of_mass())
        if pending_snapshots and pending_snapshots[0] <= 0.0:
            self.snapshot(run_dir, 0.0)
            pending_snapshots.pop(0)
        ppe_iterations = []
        wall0 = time.perf_counter()
        try:
            while t < end - 1e-12:
                next_event = next(e for e in events if e > t + 1e-12)
                dt = self.choose_dt(t, next_event)
                if dt < self.settings["dt_min"]:
                    raise SolverFailure(f"time step collapsed to {dt:.3g} s (max speed "
                                        f"{self.max_speed_seen:.3g} m/s, {self.n_fluid} fluid particles)",
                                        time=t, step=step)
                ppe_iterations.append(self.advance(t, dt, step + 1))
                t0 = time.perf_counter()
                t = next_event if abs(t + dt - next_event) < 1e-12 else t + dt
                step += 1
                self.dt_history.append(dt)
                self.check(t, step)
                run_dir.sampler.push(t, self.probe_values(t))
                centre.push(t, self.fluid_centre_of_mass())
                self.timers.add("other", t0)
                while pending_snapshots and pending_snapshots[0] <= t + 1e-12:
                    self.snapshot(run_dir, pending_snapshots.pop(0))
                progress.update(t, info=f"dt={dt:.2e} step={step} ppe_it={ppe_iterations[-1]}")
        finally:  # also after a failure: the centre of mass up to it
            run_dir.write_table(CENTRE_OF_MASS, centre.frame())
        wall = time.perf_counter() - wall0
        dts = np.array(self.dt_history) if self.dt_history else np.zeros(1)
        details = {
            "steps": step,
            "wall_time_loop_s": round(wall, 3),
            "ms_per_step": round(1000 * wall / max(step, 1), 3),
            "dt": {"min": float(dts.min()), "max": float(dts.max()), "mean": float(dts.mean()),
                   "median": float(np.median(dts)), "count": int(len(self.dt_history))},
            "pressure_solve": self.ppe.stats.as_meta(),
            "neighbour_rebuilds": self.lists.builds,
            "collisions": self.collisions,
            "max_fluid_speed_m_s": round(self.max_speed_seen, 4),
            "max_fluid_speed_by_tenth_m_s": [round(v, 4) for v in self.speed_by_window],
            "p90_fluid_speed_by_tenth_m_s": [round(v, 4) for v in self.p90_by_window],
            "timers_s": {k: round(v, 3) for k, v in self.timers.seconds.items()},
            "lattice": {"n0": self.lattice.n0, "n0_laplacian": self.lattice.n0_laplacian,
                        "lambda_m2": self.lattice.laplacian_lambda,
                        "lambda_over_l0_sq": self.lattice.laplacian_lambda / self.l0**2,
                        "F0": self.lattice.surface_vector0},
            "probe_wall_particles": {p.name: int(len(m)) for p, m in zip(case.probes, self.probe_members)},
            "probe_radius_m": self.settings["probe_radius"] * self.l0,
            "scheme": self.scheme.describe(),
            "frame": "tank frame, body force from workbench.model.motion (walls at rest)",
            "initial_water": self.initial_water(),
        }
        if self.scheme.stabiliser != "none":
            details["max_shift_over_l0"] = round(self.max_shift / self.l0, 5)
        return details
