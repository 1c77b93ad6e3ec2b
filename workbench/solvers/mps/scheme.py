"""The scheme choice: which kernel, gradient, PPE source, surface test and stabiliser a run uses.

The paper's two schemes and the enhanced one are three values of one :class:`Scheme`:

============  =======================  ========================  ==================================
              ``TRADITIONAL``          ``PRESENT``               ``ENHANCED`` (not in the paper)
============  =======================  ========================  ==================================
kernel        Eq. (5) ``koshizuka``    Eq. (6) ``nonsingular``   Eq. (6) ``nonsingular``
gradient      Eq. (3) ``difference``   Eq. (4) ``conservative``  ``corrected``: (p_j - p_i) C_i,
                                                                 Khayyer & Gotoh (2011)
PPE source    Eq. (10) ``density``     Eq. (11) ``mixed``        Eq. (11) ``mixed`` (``hs_ecs``, HS
                                                                 + ECS of Khayyer & Gotoh 2009/2011,
                                                                 is settable; docs/mps.md says why
                                                                 it is not the default)
free surface  Eq. (12) ``density``     Eqs. (13)-(14)            Eqs. (13)-(14) ``asymmetry``
                                       ``asymmetry``
stabiliser    none                     none                      ``shifting``: Lind et al. (2012)
                                                                 with the surface-normal part
                                                                 removed (OPS, Khayyer et al. 2017)
Laplacian     Eq. (8) ``eq8``, 4 l0    Eq. (8) ``eq8``, 4 l0     ``hl``: Khayyer & Gotoh (2010),
(PPE, visc.)                                                     compact radius (docs/mps.md)
============  =======================  ========================  ==================================

Each component is a plain function with one signature, taking the step's :class:`Fields` (the
particles and their neighbour lists) and the run's :class:`Parameters`; the time step calls
``scheme.pressure_gradient(...)`` etc. and never asks which scheme it runs. The components can
also be mixed through the settings (e.g. the present scheme with the traditional kernel).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import operators
from .kernels import KERNELS, LAPLACIANS, LatticeConstants


#: water's compressibility (1/Pa): the PPE regularisation of the traditional and the enhanced
#: scheme, and that of the initial (incompressible) pressure solve of every scheme
WATER_COMPRESSIBILITY = 4.5e-10


@dataclass(frozen=True)
class Parameters:
    """Numbers the scheme components need (from the settings and the lattice)."""

    lattice: LatticeConstants
    kernel: int
    rho: float
    gamma: float  # Eq. (11)
    beta: float  # Eq. (12)
    alpha: float  # Eq. (14)
    surface_low: float  # Eq. (14) only for surface_low n0 <= n <= surface_high n0
    surface_high: float
    gradient_min_reference: bool  # Eqs. (3)-(4) relative to the neighbourhood minimum
    density_relaxation: float  # factor on the Eq. (10) source (1 = as printed)
    dummy_in_gradient: bool  # dummy particles carry an extrapolated pressure into the gradient
    wall_axis: np.ndarray | None = None  # smooth walls: wall-normal part only (operators.smooth_wall_axes)
    error_compensation: bool = True  # the ECS terms of the hs_ecs source
    correction_min_eigenvalue: float = 0.2  # corrected gradient: C_i = I where M_i is nearly singular
    shifting_coefficient: float = 0.0  # A of the shifting stabiliser
    shifting_speed_floor: float = 0.0  # the shifting's speed is at least this (m/s)
    shifting_max_diffusion: float = 0.2  # its diffusion number A U dt / l0 is at most this
    #: per particle, the wall terms of the shifting's <grad C> the shift keeps (operators.smooth_wall_axes;
    #: all zeros = every term in full)
    shifting_wall_axis: np.ndarray | None = None
    walls_above_water_dry: bool = False  # a wall particle touching only surface particles has p = 0


@dataclass
class Fields:
    """What the scheme components read at the current (temporary) positions."""

    pos: np.ndarray
    vel: np.ndarray
    kind: np.ndarray
    n_fluid: int
    n_rows: int
    start: np.ndarray  # short list (re_density + skin)
    nbr: np.ndarray
    n_star: np.ndarray  # number density at these positions (rows)
    n_k: np.ndarray  # number density at the start of the step (rows)
    n_previous: np.ndarray | None = None  # number density at the start of the previous step (ECS)
    dt_previous: float = 0.0  # the previous step's dt (0 before the first step)
    # sums the step has already made in one pass (operators.neighbourhood_sums); None = compute here
    surface_norm: np.ndarray | None = None  # |F| of Eq. (13)
    divergence: np.ndarray | None = None  # <div u>
    density_rate: np.ndarray | None = None  # Dn/Dt (HS)
    wet: np.ndarray | None = None  # a fluid neighbour within re
    surface: np.ndarray | None = None  # the free-surface flags once they are known (rows)
    correction: np.ndarray | None = None  # corrective matrices C_i at these positions (fluid rows)


# ---- pressure gradient --------------------------------------------------------------------------


def gradient_eq3(fields: Fields, p: np.ndarray, params: Parameters) -> np.ndarray:  # Eq. (3)
    out = np.zeros((fields.n_fluid, 2))
    operators.gradient_difference(fields.pos, p, fields.kind, fields.start, fields.nbr, fields.n_fluid,
                                  params.lattice.re_density, params.kernel, params.lattice.n0,
                                  params.gradient_min_reference, params.dummy_in_gradient, out, params.wall_axis)
    return out


def gradient_eq4(fields: Fields, p: np.ndarray, params: Parameters) -> np.ndarray:  # Eq. (4)
    out = np.zeros((fields.n_fluid, 2))
    operators.gradient_conservative(fields.pos, p, fields.kind, fields.start, fields.nbr, fields.n_fluid,
                                    params.lattice.re_density, params.kernel, params.lattice.n0,
                                    params.gradient_min_reference, params.dummy_in_gradient, out, params.wall_axis)
    return out


def correction_matrices(fields: Fields, params: Parameters) -> np.ndarray:  # Khayyer & Gotoh (2011)
    """C_i at the fields' positions (computed once per step, kept on the fields)."""
    if fields.correction is None:
        lattice = params.lattice
        fields.correction = np.empty((fields.n_fluid, 2, 2))
        operators.correction_matrices(fields.pos, fields.kind, fields.start, fields.nbr, fields.n_fluid,
                                      lattice.re_density, params.kernel, lattice.n0, params.dummy_in_gradient,
                                      params.correction_min_eigenvalue, fields.correction)
    return fields.correction


def gradient_corrected(fields: Fields, p: np.ndarray, params: Parameters) -> np.ndarray:  # Khayyer & Gotoh (2011)
    lattice = params.lattice
    if fields.correction is None and not params.gradient_min_reference:
        # C_i is needed only here: made in the same pass as the gradient (same bits, one pass fewer)
        out = np.zeros((fields.n_fluid, 2))
        operators.gradient_corrected_in_one_pass(fields.pos, p, fields.kind, fields.start, fields.nbr, fields.n_fluid,
                                                 lattice.re_density, params.kernel, lattice.n0,
                                                 params.dummy_in_gradient, params.correction_min_eigenvalue, out)
        return out
    correction = correction_matrices(fields, params)
    out = np.zeros((fields.n_fluid, 2))
    operators.gradient_corrected(fields.pos, p, fields.kind, fields.start, fields.nbr, fields.n_fluid,
                                 lattice.re_density, params.kernel, lattice.n0, params.dummy_in_gradient, correction,
                                 params.gradient_min_reference, out)
    return out


# ---- PPE source ---------------------------------------------------------------------------------


def source_eq10(fields: Fields, surface: np.ndarray, dt: float, params: Parameters) -> np.ndarray:  # Eq. (10)
    b = np.zeros(fields.n_rows)
    operators.ppe_source_density(fields.n_star, params.lattice.n0, params.rho, dt, params.density_relaxation,
                                 surface, b)
    return b


def source_eq11(fields: Fields, surface: np.ndarray, dt: float, params: Parameters) -> np.ndarray:  # Eq. (11)
    divergence = fields.divergence
    if divergence is None:
        divergence = np.zeros(fields.n_rows)
        operators.velocity_divergence(fields.pos, fields.vel, fields.start, fields.nbr, fields.n_rows,
                                      params.lattice.re_density, params.kernel, params.lattice.n0, divergence)
    b = np.zeros(fields.n_rows)
    operators.ppe_source_mixed(divergence, fields.n_k, params.lattice.n0, params.rho, dt, params.gamma, surface, b)
    return b


def source_hs_ecs(fields: Fields, surface: np.ndarray, dt: float,
                  params: Parameters) -> np.ndarray:  # Khayyer & Gotoh (2009) HS + (2011) ECS
    rate = fields.density_rate
    if rate is None:
        rate = np.zeros(fields.n_rows)
        operators.number_density_rate(fields.pos, fields.vel, fields.start, fields.nbr, fields.n_rows,
                                      params.lattice.re_density, params.kernel, rate)
    previous = fields.n_previous if fields.n_previous is not None else fields.n_k
    b = np.zeros(fields.n_rows)
    operators.ppe_source_hs_ecs(rate, fields.n_k, previous, fields.dt_previous, params.lattice.n0, params.rho, dt,
                                surface, params.error_compensation, b)
    return b


# ---- free surface -------------------------------------------------------------------------------


def surface_eq12(fields: Fields, params: Parameters) -> np.ndarray:  # Eq. (12)
    out = np.zeros(fields.n_rows, np.bool_)
    operators.surface_by_density(fields.n_star, params.lattice.n0, params.beta, out)
    return out


def surface_eq13_14(fields: Fields, params: Parameters) -> np.ndarray:  # Eqs. (13)-(14)
    lattice = params.lattice
    norm = fields.surface_norm
    if norm is None:
        norm = np.zeros(fields.n_rows)
        operators.surface_vector_norm(fields.pos, fields.start, fields.nbr, fields.n_rows, lattice.re_density,
                                      params.kernel, lattice.n0, norm)
    out = np.zeros(fields.n_rows, np.bool_)
    operators.surface_by_asymmetry(fields.n_star, norm, lattice.n0, lattice.surface_vector0, params.alpha,
                                   params.surface_low, params.surface_high, out)
    return out


def surface_flags(scheme: "Scheme", fields: Fields, params: Parameters) -> np.ndarray:
    """The scheme's free-surface test, plus: a wall particle with no fluid neighbour within re is in
    air and carries p = 0 (the tank's walls above the water, the ceiling)."""
    flags = scheme.free_surface(fields, params)
    if fields.wet is not None:
        operators.mark_dry_walls_from(fields.kind, fields.wet, flags)
    else:
        operators.mark_dry_walls(fields.pos, fields.kind, fields.start, fields.nbr, fields.n_rows,
                                 params.lattice.re_density, flags)
    if params.walls_above_water_dry:
        operators.mark_walls_above_the_water(fields.pos, fields.kind, fields.start, fields.nbr, fields.n_rows,
                                             params.lattice.re_density, flags)
    return flags


# ---- stabiliser (after the pressure correction) -------------------------------------------------


def no_stabiliser(fields: Fields, surface: np.ndarray, dt: float, params: Parameters) -> np.ndarray | None:
    return None


def shifting(fields: Fields, surface: np.ndarray, dt: float,
             params: Parameters) -> np.ndarray:  # Lind et al. (2012); Khayyer, Gotoh & Shimizu (2017)
    """The fluid particles' displacement by the shifting stabiliser (:func:`operators.shifting_displacement`)."""
    out = np.zeros((fields.n_fluid, 2))
    lattice = params.lattice
    operators.shifting_displacement(fields.pos, fields.vel, fields.kind, surface, fields.start, fields.nbr,
                                    fields.n_fluid, lattice.re_density, params.kernel, lattice.n0,
                                    params.shifting_coefficient, lattice.l0, dt, params.shifting_speed_floor,
                                    params.shifting_max_diffusion,
                                    (params.shifting_wall_axis if params.shifting_wall_axis is not None
                                     else np.zeros(len(fields.kind), np.int8)), out)
    return out


GRADIENTS: dict[str, Callable] = {"difference": gradient_eq3, "conservative": gradient_eq4,
                                  "corrected": gradient_corrected}
SOURCES: dict[str, Callable] = {"density": source_eq10, "mixed": source_eq11, "hs_ecs": source_hs_ecs}
SURFACES: dict[str, Callable] = {"density": surface_eq12, "asymmetry": surface_eq13_14}
STABILISERS: dict[str, Callable] = {"none": no_stabiliser, "shifting": shifting}

#: where each component comes from (meta.json, docs)
SOURCES_OF = {"koshizuka": "Eq. (5)", "nonsingular": "Eq. (6)", "difference": "Eq. (3)",
              "conservative": "Eq. (4)", "corrected": "Khayyer & Gotoh (2011) corrected gradient",
              "density_source": "Eq. (10)", "mixed": "Eq. (11)",
              "hs_ecs": "Khayyer & Gotoh (2009) HS + (2011) ECS", "density_surface": "Eq. (12)",
              "asymmetry": "Eqs. (13)-(14)", "none": "none",
              "shifting": "shifting, Lind et al. (2012), surface-normal part removed (Khayyer et al. 2017)",
              "eq8": "Eq. (8)", "hl": "Khayyer & Gotoh (2010) higher-order Laplacian HL"}


@dataclass(frozen=True)
class Scheme:
    """One value of the scheme choice: names (for meta.json and docs) and the operator functions."""

    name: str
    kernel: str
    gradient: str
    source: str
    surface: str
    stabiliser: str = "none"
    laplacian: str = "eq8"  # the PPE's and the viscous term's Laplacian

    @property
    def kernel_code(self) -> int:
        return KERNELS[self.kernel]

    @property
    def laplacian_code(self) -> int:
        return LAPLACIANS[self.laplacian]

    @property
    def pressure_gradient(self) -> Callable:
        return GRADIENTS[self.gradient]

    @property
    def ppe_source(self) -> Callable:
        return SOURCES[self.source]

    @property
    def free_surface(self) -> Callable:
        return SURFACES[self.surface]

    @property
    def stabilise(self) -> Callable:
        return STABILISERS[self.stabiliser]

    def describe(self) -> dict[str, str]:
        source_key = "density_source" if self.source == "density" else self.source
        surface_key = "density_surface" if self.surface == "density" else self.surface
        return {"name": self.name,
                "kernel": f"{self.kernel} {SOURCES_OF[self.kernel]}",
                "gradient": f"{self.gradient} {SOURCES_OF[self.gradient]}",
                "ppe_source": f"{self.source} {SOURCES_OF[source_key]}",
                "free_surface": f"{self.surface} {SOURCES_OF[surface_key]}",
                "stabiliser": f"{self.stabiliser} ({SOURCES_OF[self.stabiliser]})",
                "laplacian": f"{self.laplacian} {SOURCES_OF[self.laplacian]}"}


PRESENT = Scheme("present", kernel="nonsingular", gradient="conservative", source="mixed", surface="asymmetry")
TRADITIONAL = Scheme("traditional", kernel="koshizuka", gradient="difference", source="density", surface="density")
ENHANCED = Scheme("enhanced", kernel="nonsingular", gradient="corrected", source="mixed", surface="asymmetry",
                  stabiliser="shifting", laplacian="hl")
SCHEMES = {"present": PRESENT, "traditional": TRADITIONAL, "enhanced": ENHANCED}

#: setting name -> (allowed values) for the components
COMPONENT_CHOICES = {"kernel": tuple(KERNELS), "gradient": tuple(GRADIENTS), "ppe_source": tuple(SOURCES),
                     "surface_detection": tuple(SURFACES), "stabiliser": tuple(STABILISERS),
                     "laplacian": tuple(LAPLACIANS)}
