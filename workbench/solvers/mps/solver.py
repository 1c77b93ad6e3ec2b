"""The ``mps``, ``mps-traditional`` and ``mps-enhanced`` solvers: settings, their checks, and the run
(method: the package docstring, :mod:`workbench.solvers.mps`; docs/mps.md)."""


from __future__ import annotations

import math

from workbench.model.case import Case
from workbench.errors import InputError
from workbench.solvers.perturbation import POSITION_FRACTION
from workbench.solvers.base import INITIAL_WATER_TOLERANCE_PCT, Solver, SolverResult
from workbench.solvers.settings import SettingTable, choice, flag, fraction, integer, number, positive, resolution
from .scheme import COMPONENT_CHOICES, ENHANCED, PRESENT, TRADITIONAL, WATER_COMPRESSIBILITY, Scheme

#: default spacing (m) and the largest particle count a default/quick run aims at
DEFAULT_SPACING = {"default": 0.006, "quick": 0.012}
MAX_FLUID_PARTICLES = {"default": 40_000, "quick": 3_000}

def default_resolution(case: Case, profile: str) -> float:
    """The profile's spacing (coarser where the water would need too many particles), and for a
    layer the nearest spacing that divides its depth into whole rows: a lattice holds whole rows, so
    spheric10's 93 mm at 12 mm would be 7 rows, 84 mm, a layer 10 % too shallow whose waves are
    slower (docs/mps.md, "Tanks of one's own"); 93 / 8 = 11.625 mm holds it. A spacing given with
    --resolution is taken as given (the run says how much water it holds)."""
    base = DEFAULT_SPACING.get(profile, DEFAULT_SPACING["default"])
    cap = MAX_FLUID_PARTICLES.get(profile, MAX_FLUID_PARTICLES["default"])
    finest = math.sqrt(case.water.area / cap)
    spacing = max(base, finest)
    depth = case.water.depth
    if depth:
        rows = max(1, round(depth / spacing))
        if depth / rows < finest * (1 - 1e-9):  # one row more than the particle cap allows
            rows = max(1, math.floor(depth / finest))
        spacing = depth / rows
    return round(spacing, 9)


def mps_settings(scheme: Scheme, gradient_reference: str, compressibility: float) -> SettingTable:
    """The settings of the paper's two schemes; ``scheme`` and the two arguments are what the variants
    change (the schemes' components as defaults: any of them can be mixed through ``--set``)."""
    return SettingTable(
        resolution(default_resolution, "particle spacing l0",
                   default_text="0.006 (quick 0.012), coarser if the water would need more than 40 000 "
                                "(quick 3 000) particles; for a layer the nearest spacing that divides its depth "
                                "(spheric10's 93 mm: 5.8125, quick 11.625 mm)"),
        choice("kernel", scheme.kernel, COMPONENT_CHOICES["kernel"],
               "weight function: nonsingular = Eq. (6), koshizuka = Eq. (5)"),
        choice("gradient", scheme.gradient, COMPONENT_CHOICES["gradient"],
               "pressure gradient: conservative = Eq. (4), difference = Eq. (3), corrected = (p_j - p_i) with "
               "Khayyer & Gotoh's (2011) correction matrix (mps-enhanced)"),
        choice("gradient_reference", gradient_reference, ("self", "min"),
               "reference pressure of the gradient: self = as printed (Eq. (3): phi_j - phi_i, Eq. (4): phi_j + "
               "phi_i), min = relative to the neighbourhood minimum p_hat (Eq. (3): phi_j - p_hat, Koshizuka & "
               "Oka; Eq. (4): phi_j + phi_i - 2 p_hat)"),
        choice("ppe_source", scheme.source, COMPONENT_CHOICES["ppe_source"],
               "PPE source: mixed = Eq. (11), density = Eq. (10), hs_ecs = Khayyer & Gotoh's HS (2009) + ECS "
               "(2011) (mps-enhanced)"),
        choice("surface_detection", scheme.surface, COMPONENT_CHOICES["surface_detection"],
               "free surface: asymmetry = Eqs. (13)-(14), density = Eq. (12)"),
        positive("re_number_density", 2.1, "radius re of number density, gradient, divergence, surface vector", "l0"),
        positive("re_laplacian", 4.0, "radius re of the Laplacian (Eq. (8) or HL): viscosity and PPE", "l0"),
        choice("laplacian", scheme.laplacian, COMPONENT_CHOICES["laplacian"],
               "Laplacian of the PPE and the viscous term: eq8 = Eq. (8), hl = Khayyer & Gotoh's (2010) "
               "higher-order Laplacian, weight d2W/dr2 + (1/r) dW/dr (mps-enhanced)"),
        fraction("gamma", 0.01, "blending parameter gamma of the mixed source Eq. (11)"),
        fraction("density_source_relaxation", 1.0,
                 "factor on the density source of Eq. (10) (1 = as printed; some MPS codes use ~0.2 to damp the "
                 "1 / dt^2 source, which also hides its noise: see docs/mps.md)"),
        fraction("beta", 0.97, "Eq. (12): surface where n* < beta n0"),
        fraction("alpha", 0.9, "Eq. (14): surface where |F| > alpha |F|0"),
        fraction("surface_n_low", 0.8, "Eq. (14) judged only for n >= surface_n_low n0 (below: always surface)"),
        fraction("surface_n_high", 0.97, "Eq. (14) judged only for n <= surface_n_high n0 (above: never surface)"),
        positive("courant", 0.2, "time step dt = courant l0 / max|u| (capped by dt_max)"),
        number("acceleration_number", 0.25, "also dt <= acceleration_number sqrt(l0 / a), a = the largest "
               "pressure acceleration of the previous step (0 = off)", minimum=0.0),
        positive("dt_max", 1.0e-3, "largest time step", "s"),
        positive("dt_min", 1.0e-7, "the run fails when the time step would drop below this", "s"),
        positive("ppe_tolerance", 1.0e-8, "relative residual ||b - A p|| / ||b|| of the pressure solve"),
        integer("ppe_max_iterations", 500, "CG iterations before a pressure solve counts as not converged", minimum=1),
        choice("amg_method", "rs", ("rs", "sa"),
               "multigrid preconditioner: rs = classical Ruge-Stueben, sa = smoothed aggregation"),
        integer("amg_rebuild_every", 1000, "renew the multigrid set-up (its coarse levels) at least every this many "
                "steps", minimum=1),
        integer("amg_rebuild_iterations", 20, "renew it at once when a solve took more CG iterations than this",
                minimum=1),
        integer("amg_rebuild_excess", 40, "renew it when the CG iterations since the set-up exceed those of its "
                "first solve by this many in total (a set-up costs about 40 iterations)", minimum=1),
        number("compressibility", compressibility, "quasi-compressibility kappa: the PPE is -<lap p> + rho kappa / "
               "dt^2 (p - p_previous) = b (sound speed 1 / sqrt(rho kappa); also keeps A regular in a full tank)",
               "1/Pa", minimum=0.0),
        flag("clip_negative_pressure", True, "set negative pressures to zero after each solve"),
        flag("collision", True, "apply the particle collision model"),
        positive("collision_distance", 0.8, "pairs closer than this and still approaching collide", "l0"),
        fraction("collision_restitution", 0.2, "restitution coefficient e of the collision model"),
        choice("dummy_pressure", "extrapolated", ("extrapolated", "none"),
               "extrapolated = dummy particles enter the pressure gradient with their wall particle's pressure "
               "extrapolated hydrostatically; none = they are left out of the gradient"),
        flag("smooth_walls", True, "wall and dummy particles enter the pressure gradient with their wall-normal "
             "component only (flat, free-slip walls; false = the full lattice terms, a corrugated wall under Eq. "
             "(4)); Eqs. (3)-(4) only"),
        positive("probe_radius", 1.0, "probe pressure = mean over wall particles within this distance of the probe",
                 "l0"),
        integer("wall_layers", 1, "layers of wall particles (pressure solved)", minimum=1),
        integer("dummy_layers", 2, "layers of dummy particles behind the walls (number density only)", minimum=0),
        positive("neighbour_skin", 0.5, "Verlet skin: lists are rebuilt when a particle moved half of it", "l0"),
    )


#: the enhanced scheme's own settings (mps-enhanced only)
ENHANCED_SETTINGS = (
    choice("stabiliser", ENHANCED.stabiliser, COMPONENT_CHOICES["stabiliser"],
           "particle stabiliser after the pressure correction: shifting = Lind et al. (2012) shifting with the "
           "free-surface normal part removed (Khayyer et al. 2017), none = off"),
    number("shifting_coefficient", 5.0, "A of the shifting dr = -A l0 max(|u|, U) dt <grad C> (0 = off)",
           minimum=0.0),
    number("shifting_speed_floor", 1.0, "U of the shifting as a multiple of sqrt(|g| l0) (0 = the particle speed "
           "alone)", minimum=0.0),
    number("shifting_max_diffusion", 0.2, "the shifting's diffusion number A max(|u|, U) dt / l0 is capped at this "
           "(explicit stability of the position diffusion)", minimum=0.0, maximum=0.5),
    choice("shifting_walls", "normal", ("normal", "full"),
           "the wall and dummy neighbours in the shifting's <grad C>: normal = their wall-normal component only "
           "(a flat wall for the shift), full = their whole term (the first versions)"),
    flag("error_compensation", True, "add Khayyer & Gotoh's (2011) error-compensating terms ECS to the HS source"),
    flag("ppe_air_neighbours", True, "the part of a full tank's Laplacian stencil that no particle occupies (air) "
         "enters the PPE as neighbours at p = 0 (false: left out, Eq. (8) as printed)"),
    flag("walls_above_water_dry", True, "a wall particle whose fluid neighbours within re are all surface particles "
         "has p = 0 (it stands above the water line)"),
    choice("particle_layout", "wall_lines", ("wall_lines", "midway"),
           "where the particles sit: wall_lines = wall particles on the tank outline, fluid from l0 (the "
           "paper's; the effective walls half a spacing inside), midway = the outlines half a spacing outside "
           "and the fluid on the cell centres (the effective walls are the tank's)"),
    choice("surface_pressure", "zero", ("zero", "half_spacing"),
           "the Dirichlet value of a surface particle: zero = p = 0 at its centre (the paper's), half_spacing "
           "= rho (l0 / 2) max(0, -f . n), the pressure half a spacing below a surface of normal n under the "
           "body force f, so that p = 0 lies on its cell's surface"),
    number("correction_min_eigenvalue", 0.2, "corrected gradient: the correction matrix is the identity where the "
           "smaller eigenvalue of its inverse is below this (1 on a full lattice, 1/2 at a flat free surface)",
           minimum=0.0, maximum=1.0, minimum_open=True),
)


class MPSSolver(Solver):
    name = "mps"
    variant = "present"
    version = "4"
    uses_threads = True
    plan_order = 20
    report_order = 10
    reference_rank = 20
    colour = "tab:blue"
    description = ("semi-implicit MPS, present scheme of Zhang, Wan & Hino (2014): kernel (6), gradient (4), "
                   "mixed PPE source (11), surface (13)-(14); tank frame")
    scheme: Scheme = PRESENT
    ensemble_perturbation = (f"every fluid particle of the initial lattice moved by a uniform random vector of at "
                             f"most {POSITION_FRACTION:.1%} of the particle spacing in x and in y (from the seed)")

    #: measured: the same code gave the enhanced scheme's free-sloshing period error 1.9 % on one machine
    #: and 4.2 % on another (and the mps-traditional hydrostatic error 16.2 and 7.4 %), while the level
    #: set's and interFoam's verification values agreed to every digit (docs/mps.md)
    chaotic = True

    def perturbation(self, case: Case, settings: dict) -> str:
        return f"{self.ensemble_perturbation}, i.e. at most {POSITION_FRACTION * settings['resolution'] * 1e3:.3g} mm"
    #: Eq. (4) as printed (gradient_reference = self). Its repulsion is proportional to the pressure
    #: itself, which gives the particle ensemble a shear stiffness of the order of the pressure: the
    #: small-amplitude sloshing period is 30 % short at 10 mm and 21 % at 6 mm. ``min`` (relative to
    #: the neighbourhood minimum) removes most of that but leaves a fluid at rest that never settles
    #: (docs/mps.md, the free-sloshing limitation).
    #: Tanaka & Masunaga's (2010, the paper's ref. [13]) quasi-compressibility kappa = 1e-7 1/Pa, i.e.
    #: a sound speed 1 / sqrt(rho kappa) = 100 m/s: without it the Eq. (4) + Eq. (11) pressure flips
    #: between ~0 and several times hydrostatic from one step to the next and the dam break blows up
    #: at l0 <= a/30 (docs/mps.md, "Quasi-compressibility")
    settings = mps_settings(PRESENT, gradient_reference="self", compressibility=1.0e-7)

    def bench_settings(self, case: Case):
        return [("default", {})]

    def check_settings(self, case: Case, settings: dict) -> None:
        def bad(key, problem, allowed):
            return InputError(None, f"--set {key}", problem, allowed)

        l0 = settings["resolution"]
        short = min(case.tank.length, case.tank.height)
        if l0 > short / 4:
            raise InputError(None, "--resolution", f"{l0:g} m is too coarse for a {short:g} m tank side",
                             f"resolution <= {short / 4:g} m")
        if settings["surface_n_low"] > settings["surface_n_high"]:
            raise bad("surface_n_low", "is above surface_n_high", "surface_n_low <= surface_n_high")
        if settings["re_number_density"] > settings["re_laplacian"]:
            raise bad("re_number_density", "is larger than re_laplacian", "re_number_density <= re_laplacian")
        if settings["laplacian"] == "hl" and _on_a_lattice_distance(settings["re_laplacian"]):
            raise bad("re_laplacian", f"{settings['re_laplacian']!r} is a lattice distance sqrt(i^2 + j^2): the HL "
                      "weight does not vanish at re, so lattice neighbours exactly at re would be in or out by "
                      "rounding", "a radius between lattice distances, e.g. 2.1, 2.3, 2.6, 3.1, 3.9")
        if settings["gradient"] == "corrected":
            if settings["smooth_walls"]:
                raise bad("smooth_walls", "applies to Eqs. (3)-(4) only: the corrected gradient needs every "
                          "neighbour's full term to stay exact", "false with gradient = corrected")

    def scheme_for(self, settings: dict) -> Scheme:
        """The scheme the settings choose: this solver's own, or "custom" when a component was changed."""
        return Scheme(self.scheme.name if _same(self.scheme, settings) else "custom", kernel=settings["kernel"],
                      gradient=settings["gradient"], source=settings["ppe_source"],
                      surface=settings["surface_detection"], stabiliser=settings.get("stabiliser", "none"),
                      laplacian=settings["laplacian"])

    def run(self, case: Case, settings: dict, run_dir, progress) -> SolverResult:
        from .simulation import Simulation

        scheme = self.scheme_for(settings)
        progress.message(f"MPS {scheme.name}: building particles at l0 = {settings['resolution']:g} m")
        sim = Simulation(case, settings, scheme)
        if sim.n_fluid == 0:
            raise InputError(case.path, "water", f"no fluid particle fits at l0 = {settings['resolution']:g} m",
                             "a finer --resolution or more water")
        water = sim.initial_water()
        if abs(water["error_pct"]) > INITIAL_WATER_TOLERANCE_PCT:
            progress.message(f"MPS {scheme.name}: the particles hold {water['error_pct']:+.1f} % of the case's water "
                             f"({water['particle_area_m2']:.4g} against {water['case_area_m2']:.4g} m2: whole rows and "
                             f"columns of l0 = {settings['resolution']:g} m); a spacing that divides the depth "
                             "holds it better (meta.json details.initial_water)")
        details = sim.run(run_dir, progress)
        particles = sim.particles
        return SolverResult(
            steps=details.pop("steps"),
            counts={"fluid_particles": particles.n_fluid, "wall_particles": particles.n_wall,
                    "dummy_particles": particles.n_dummy, "particles": particles.n},
            resolution=float(settings["resolution"]),
            details=details,
        )

    #: particles (fluid, wall, dummy): 2.3-4.2 kB a particle measured (71 000 particles 0.5 GB,
    #: 270 000 particles 1 GB), so 1 million hold about 2.5-4 GB
    max_elements = 1_000_000
    element_name = "particles"

    def element_count(self, case: Case, settings: dict) -> int:
        """Fluid particles (water area / l0^2) and the wall and dummy layers along the tank walls."""
        l0 = settings["resolution"]
        layers = settings.get("wall_layers", 1) + settings.get("dummy_layers", 2)
        estimate = case.water.area / l0 / l0 + layers * 2.0 * (case.tank.length + case.tank.height) / l0
        return int(min(estimate, 1e15))


def _on_a_lattice_distance(radius: float, tol: float = 1e-6) -> bool:
    """Whether ``radius`` (x l0) is sqrt(i^2 + j^2) for some integers i, j."""
    m = int(math.ceil(radius)) + 1
    return any(abs(math.hypot(i, j) - radius) < tol for i in range(m + 1) for j in range(m + 1))


def _same(scheme: Scheme, settings: dict) -> bool:
    return (scheme.kernel, scheme.gradient, scheme.source, scheme.surface, scheme.stabiliser, scheme.laplacian) == (
        settings["kernel"], settings["gradient"], settings["ppe_source"], settings["surface_detection"],
        settings.get("stabiliser", "none"), settings["laplacian"])


class MPSTraditionalSolver(MPSSolver):
    name = "mps-traditional"
    variant = "traditional"
    plan_order = 30
    report_order = 20
    reference_rank = 40
    colour = "tab:cyan"
    description = ("semi-implicit MPS, traditional scheme: kernel (5), gradient (3), PPE source (10), "
                   "surface (12); tank frame")
    scheme = TRADITIONAL
    #: Koshizuka & Oka's (1996) own form of Eq. (3), with the neighbourhood minimum in place of phi_i:
    #: Eq. (3) as printed is unstable even in a tank at rest (docs/mps.md). The Eq. (10) source is
    #: used as printed (relaxation 1), so that the comparison with the present scheme is fair; water's
    #: own compressibility: the traditional scheme as Koshizuka & Oka ran it
    settings = mps_settings(TRADITIONAL, gradient_reference="min", compressibility=WATER_COMPRESSIBILITY)


class MPSEnhancedSolver(MPSSolver):
    """MPS as the current literature recommends it for violent sloshing (not in the paper; docs/mps.md,
    "mps-enhanced", gives every equation with its source and the measurements behind each choice)."""

    name = "mps-enhanced"
    variant = "enhanced"
    #: 2: the higher-order Laplacian (HL) of Khayyer & Gotoh (2010) at a compact radius in the PPE and
    #: the viscous term, instead of Eq. (8) at 4 l0; 3: the pressure solve to a relative residual of
    #: 1e-7 instead of 1e-8 (docs/mps.md, "Speed, issue 25, second part"); 4: the Courant number 0.3
    #: instead of 0.2 (docs/mps.md, "Speed, issue 25, third part"); 5: the shifting sees the walls'
    #: normal component only (docs/mps.md, "Shifting along the walls") and the pressure solve goes to
    #: 1e-6 (docs/mps.md, "Speed, issue 25, fifth part"). The midway layout and the half-spacing
    #: surface pressure are settings, measured and not taken (docs/mps.md, "Tanks of one's own")
    version = "5"
    plan_order = 35
    report_order = 25
    reference_rank = 15
    colour = "tab:purple"
    description = ("semi-implicit MPS, enhanced (not the paper's): kernel (6), first-order corrected gradient "
                   "(p_j - p_i) C_i (Khayyer & Gotoh 2011), mixed PPE source (11), surface (13)-(14), particle "
                   "shifting without its surface-normal part (Lind et al. 2012, Khayyer et al. 2017); tank frame")
    scheme = ENHANCED
    settings = mps_settings(ENHANCED, gradient_reference="self", compressibility=WATER_COMPRESSIBILITY).plus(
        *ENHANCED_SETTINGS).with_defaults(
        # the collision model as a dynamic stabiliser: a pair closer than 0.9 l0 that still
        # approaches loses its approach velocity, no rebound (docs/mps.md)
        collision_distance=0.9, collision_restitution=0.0,
        # the corrected gradient needs every neighbour's full term to stay exact
        smooth_walls=False,
        # Khayyer & Gotoh's (2010) HL on a compact support, its radius chosen by measurement among
        # 2.1-2.6 (docs/mps.md, "The Laplacian")
        re_laplacian=2.1,
        # the pressure solve's relative residual (the paper's schemes: 1e-8): 1e-6 leaves the pressure
        # within ~2e-4 Pa of the converged solution (1e-7 of the hydrostatic pressure, 3e-6 of rho g l0)
        # and saves one CG iteration in seven (docs/mps.md, "Speed, issue 25, fifth part")
        ppe_tolerance=1.0e-6,
        # dt = 0.3 l0 / max|u| instead of 0.2: 30 % fewer steps in the violent phase (the splashes set
        # max|u|), the same bits while dt_max binds (the first two seconds of case1 at 6 mm), the
        # later impacts within the scheme's scatter (docs/mps.md, "Speed, issue 25, third part")
        courant=0.3)


__all__ = ["MPSSolver", "MPSTraditionalSolver", "MPSEnhancedSolver", "default_resolution"]
