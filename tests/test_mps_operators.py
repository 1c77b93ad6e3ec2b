"""MPS discrete operators on a regular lattice against analytic values, for both kernels.

On a full square lattice the MPS models are exact for low-order fields: the gradient models
Eqs. (3)-(4) return the gradient of a linear field, the Laplacian model Eq. (8) with lambda of
Eq. (9) returns 2 D = 4 for phi = x^2 + y^2, the number density Eq. (7) is n0 and the surface
vector Eq. (13) vanishes inside and equals |F|0 on a straight edge.
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.model.case import load_case
from workbench.solvers.mps import operators
from workbench.solvers.mps.kernels import KOSHIZUKA, NONSINGULAR, kernel_weight, lattice_constants
from workbench.solvers.mps.neighbours import VerletLists
from workbench.solvers.mps.particles import FLUID, WALL, DUMMY, build_particles
from workbench.solvers.mps.scheme import PRESENT, TRADITIONAL, Fields, Parameters, surface_flags

L0 = 0.01
KERNELS = [pytest.param(KOSHIZUKA, id="kernel-eq5"), pytest.param(NONSINGULAR, id="kernel-eq6")]


def lattice_block(m: int, l0: float = L0):
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    pos = np.column_stack([i.ravel(), j.ravel()]).astype(float) * l0
    return np.ascontiguousarray(pos + 0.1)  # off the origin: no special coordinates


def lists_for(pos, n_rows, re_n, re_lap):
    lo, hi = pos.min(axis=0) - 1e-3, pos.max(axis=0) + 1e-3
    v = VerletLists((lo[0], lo[1], hi[0], hi[1]), n_rows, n_rows, re_n, re_lap, 0.0)
    v.update(pos)
    return v


def interior(pos, l0, margin):
    lo, hi = pos.min(axis=0) + margin * l0, pos.max(axis=0) - margin * l0
    return np.flatnonzero(np.all((pos >= lo - 1e-12) & (pos <= hi + 1e-12), axis=1))


def test_kernel_values():
    re = 2.1
    r = np.array([0.0, 1.0, 2.0, 2.1, 3.0])
    eq6 = kernel_weight(r, re, NONSINGULAR)
    assert eq6[0] == pytest.approx(1 / 0.15 - 1)  # finite at r = 0
    assert eq6[1] == pytest.approx(re / (0.85 + 0.15 * re) - 1)
    assert eq6[3] == 0.0 and eq6[4] == 0.0
    eq5 = kernel_weight(r[1:], re, KOSHIZUKA)
    assert eq5[0] == pytest.approx(re - 1) and eq5[1] == pytest.approx(re / 2 - 1)
    assert eq5[2] == 0.0
    # Eq. (6) has the shape of Eq. (5) (decreasing, zero at re) but no singularity
    rr = np.linspace(0, re, 50)
    assert np.all(np.diff(kernel_weight(rr, re, NONSINGULAR)) < 0)


@pytest.mark.parametrize("kernel", KERNELS)
def test_lattice_constants_match_a_direct_sum(kernel):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = lattice_block(15)
    centre = int(np.argmin(np.hypot(*(pos - pos.mean(axis=0)).T)))
    r = np.hypot(*(pos - pos[centre]).T)
    r = r[r > 0]
    assert lat.n0 == pytest.approx(kernel_weight(r, 2.1 * L0, kernel).sum(), rel=1e-12)
    w = kernel_weight(r, 4.0 * L0, kernel)
    assert lat.laplacian_lambda == pytest.approx((w * r**2).sum() / w.sum(), rel=1e-12)  # Eq. (9)
    # lambda is a mean square distance inside re_lap: between l0^2 and re_lap^2
    assert L0**2 < lat.laplacian_lambda < (4.0 * L0) ** 2


@pytest.mark.parametrize("kernel", KERNELS)
def test_number_density_is_n0_inside_a_lattice(kernel):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = lattice_block(14)
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    n = np.zeros(len(pos))
    operators.number_density(pos, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel, n)
    inner = interior(pos, L0, 3)
    np.testing.assert_allclose(n[inner], lat.n0, rtol=1e-12)
    corner = int(np.argmin(pos.sum(axis=1)))
    assert n[corner] < 0.5 * lat.n0  # a quarter of the neighbourhood is missing there


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("form", ["eq3", "eq3-min", "eq4", "eq4-min"])
def test_gradient_of_a_linear_field_is_exact(kernel, form):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = lattice_block(14)
    kind = np.full(len(pos), FLUID, np.int8)
    phi = 3.0 + 120.0 * pos[:, 0] - 45.0 * pos[:, 1]
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    g = np.zeros((len(pos), 2))
    use_min = form.endswith("-min")
    if form.startswith("eq3"):
        operators.gradient_difference(pos, phi, kind, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel, lat.n0,
                               use_min, True, g)
    else:
        operators.gradient_conservative(pos, phi, kind, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel, lat.n0,
                                 use_min, True, g)
    inner = interior(pos, L0, 3)
    np.testing.assert_allclose(g[inner], np.tile([120.0, -45.0], (len(inner), 1)), rtol=1e-9, atol=1e-9)


def test_conservative_gradient_of_a_constant_vanishes_inside_and_pushes_outward_at_an_edge():
    kernel = NONSINGULAR
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = lattice_block(12)
    kind = np.full(len(pos), FLUID, np.int8)
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    g = np.zeros((len(pos), 2))
    operators.gradient_conservative(pos, np.full(len(pos), 1000.0), kind, v.short_start, v.short_nbr, len(pos),
                             lat.re_density, kernel, lat.n0, False, True, g)
    inner = interior(pos, L0, 3)
    np.testing.assert_allclose(g[inner], 0.0, atol=1e-8)
    top_middle = int(np.argmin(np.hypot(pos[:, 0] - pos[:, 0].mean(), pos[:, 1] - pos[:, 1].max())))
    assert g[top_middle, 1] < 0.0  # -grad p / rho points up: out of the block (Eq. (4) is repulsive)
    # relative to the neighbourhood minimum a constant pressure exerts no force anywhere, edges included
    operators.gradient_conservative(pos, np.full(len(pos), 1000.0), kind, v.short_start, v.short_nbr, len(pos),
                             lat.re_density, kernel, lat.n0, True, True, g)
    np.testing.assert_allclose(g, 0.0, atol=1e-8)


@pytest.mark.parametrize("kernel", KERNELS)
def test_laplacian_of_a_quadratic_field_is_exact(kernel):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = lattice_block(16)
    kind = np.full(len(pos), FLUID, np.int8)
    x, y = pos[:, 0], pos[:, 1]
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    lap = np.zeros(len(pos))
    operators.laplacian_of_scalar(pos, x**2 + y**2, kind, v.long_start, v.long_nbr, len(pos), lat.re_laplacian, kernel,
                           lat.laplacian_coefficient, lap)
    inner = interior(pos, L0, 5)
    np.testing.assert_allclose(lap[inner], 4.0, rtol=1e-9)
    # the vector form (viscous term) on u = (x^2, 3 y^2): lap u = (2, 6)
    field = np.column_stack([x**2, 3 * y**2])
    lapv = np.zeros((len(pos), 2))
    operators.laplacian_of_vector(pos, field, v.long_start, v.long_nbr, len(pos), lat.re_laplacian, kernel,
                           lat.laplacian_coefficient, lapv)
    np.testing.assert_allclose(lapv[inner], np.tile([2.0, 6.0], (len(inner), 1)), rtol=1e-9)


@pytest.mark.parametrize("kernel", KERNELS)
def test_surface_vector_vanishes_inside_and_is_f0_on_a_straight_edge(kernel):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = lattice_block(14)
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    f = np.zeros(len(pos))
    operators.surface_vector_norm(pos, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel, lat.n0, f)
    inner = interior(pos, L0, 3)
    np.testing.assert_allclose(f[inner], 0.0, atol=1e-12)
    top = np.flatnonzero((np.abs(pos[:, 1] - pos[:, 1].max()) < 1e-12)
                         & (pos[:, 0] > pos[:, 0].min() + 2.5 * L0) & (pos[:, 0] < pos[:, 0].max() - 2.5 * L0))
    np.testing.assert_allclose(f[top], lat.surface_vector0, rtol=1e-12)


def _surface_flags(pos, kind, n_rows, scheme, kernel, n_fluid=None):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    v = lists_for(pos, n_rows, lat.re_density, lat.re_laplacian)
    n = np.zeros(n_rows)
    operators.number_density(pos, v.short_start, v.short_nbr, n_rows, lat.re_density, kernel, n)
    params = Parameters(lattice=lat, kernel=kernel, rho=1000.0, gamma=0.01, density_relaxation=1.0, beta=0.97,
                        alpha=0.9, surface_low=0.8, surface_high=0.97, gradient_min_reference=False,
                        dummy_in_gradient=True)
    fields = Fields(pos, np.zeros_like(pos), kind, n_fluid or n_rows, n_rows, v.short_start, v.short_nbr, n, n)
    return surface_flags(scheme, fields, params)


@pytest.mark.parametrize("scheme", [PRESENT, TRADITIONAL], ids=["present", "traditional"])
def test_surface_detection_on_a_block_flags_the_outer_layer_only(scheme):
    pos = lattice_block(12)
    kind = np.full(len(pos), FLUID, np.int8)
    flags = _surface_flags(pos, kind, len(pos), scheme, scheme.kernel_code)
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    outer = np.any((np.abs(pos - lo) < 1e-12) | (np.abs(pos - hi) < 1e-12), axis=1)
    assert flags[outer].all()
    assert not flags[~outer].any()


@pytest.mark.parametrize("scheme", [PRESENT, TRADITIONAL], ids=["present", "traditional"])
def test_surface_detection_in_a_filled_tank_flags_the_top_row_and_dry_walls(scheme):
    case = load_case("case1")
    particles = build_particles(case, L0)
    n_fluid = particles.n_fluid
    flags = _surface_flags(particles.pos, particles.kind, particles.n_rows, scheme, scheme.kernel_code, n_fluid)
    fluid_y = particles.pos[:n_fluid, 1]
    top = np.abs(fluid_y - fluid_y.max()) < 1e-9
    assert flags[:n_fluid][top].all() and not flags[:n_fluid][~top].any()
    wall = particles.pos[n_fluid:particles.n_rows]
    wet = wall[:, 1] <= fluid_y.max() - 1e-9
    assert not flags[n_fluid:][wet].any()  # walls below the water take part in the PPE
    high = wall[:, 1] > fluid_y.max() + 1.5 * L0
    assert flags[n_fluid:][high].all()  # dry walls: p = 0


def test_case1_particle_counts_match_the_paper_at_6_mm():
    particles = build_particles(load_case("case1"), 0.006)
    assert particles.n_fluid == 3980 and particles.n == 5804  # the paper: 3 980 fluid, 5 804 in all
    assert (particles.kind == WALL).sum() == 600 and (particles.kind == DUMMY).sum() == 1224
    # the fluid fills the layer: 20 rows up to the still level, one l0 off every wall
    fluid_y = particles.pos[: particles.n_fluid, 1]
    assert fluid_y.min() == pytest.approx(0.006) and fluid_y.max() == pytest.approx(0.12)


def test_ppe_matrix_is_symmetric_with_dirichlet_rows_for_surface_particles():
    import scipy.sparse as sp

    kernel = NONSINGULAR
    case = load_case("case1")
    particles = build_particles(case, 0.02)
    lat = lattice_constants(0.02, 2.1, 4.0, kernel)
    n_rows, n_fluid = particles.n_rows, particles.n_fluid
    v = VerletLists((-0.1, -0.1, 1.3, 0.7), n_rows, n_fluid, lat.re_density, lat.re_laplacian, 0.0)
    v.update(particles.pos)
    surface = np.zeros(n_rows, np.bool_)
    surface[:n_fluid] = particles.pos[:n_fluid, 1] > 0.11
    ip, ix, d = operators.ppe_matrix(particles.pos, particles.kind, surface, v.long_start, v.long_nbr, n_rows,
                                     lat.re_laplacian, kernel, lat.laplacian_coefficient, 0.0, 7.0)
    A = sp.csr_matrix((d, ix, ip), shape=(n_rows, n_rows))
    assert np.all(ix[ip[:-1]] == np.arange(n_rows))  # the diagonal is each row's first entry (ppe.py)
    assert abs(A - A.T).max() < 1e-9 * abs(A).max()
    s = np.flatnonzero(surface)
    assert np.allclose(A[s].toarray()[np.arange(len(s)), s], 7.0) and A[s].nnz == len(s)


def test_smooth_walls_push_only_along_the_wall_normal():
    """With smooth walls a fluid particle over the bottom wall lattice, under a uniform pressure, feels
    no tangential push from the wall and dummy particles wherever it sits along the wall (without
    them the lattice is a corrugation); the normal push is unchanged; the axes are right."""
    case = load_case("case1")
    particles = build_particles(case, L0, 1, 2)
    pos0, kind0 = particles.pos, particles.kind
    axes = operators.smooth_wall_axes(pos0, kind0, case.tank.length, case.tank.height, 1e-6 * L0)
    solid = kind0 != FLUID
    bottom = solid & (pos0[:, 1] < 1e-9) & (pos0[:, 0] > 1e-9) & (pos0[:, 0] < 1.2 - 1e-9)
    left = solid & (pos0[:, 0] < 1e-9) & (pos0[:, 1] > 1e-9) & (pos0[:, 1] < 0.6 - 1e-9)
    assert np.all(axes[bottom] == 2) and np.all(axes[left] == 1) and np.all(axes[kind0 == FLUID] == 0)
    assert np.count_nonzero(solid & (axes == 0)) == 4 * 9  # the 3 x 3 corner blocks
    walls = pos0[solid]
    lat = lattice_constants(L0, 2.1, 4.0, NONSINGULAR)
    for shift in (0.0, 0.25, 0.5):
        pos = np.ascontiguousarray(np.vstack([[0.6 + shift * L0, 0.9 * L0], walls]))
        kind = np.concatenate([[FLUID], kind0[solid]]).astype(np.int8)
        ax = np.concatenate([[0], axes[solid]]).astype(np.int8)
        v = lists_for(pos, 1, lat.re_density, lat.re_laplacian)
        p = np.full(len(pos), 1000.0)
        rough, smooth = np.zeros((1, 2)), np.zeros((1, 2))
        operators.gradient_conservative(pos, p, kind, v.short_start, v.short_nbr, 1, lat.re_density, NONSINGULAR, lat.n0,
                                 False, True, rough)
        operators.gradient_conservative(pos, p, kind, v.short_start, v.short_nbr, 1, lat.re_density, NONSINGULAR, lat.n0,
                                 False, True, smooth, ax)
        assert smooth[0, 0] == pytest.approx(0.0, abs=1e-9 * abs(smooth[0, 1]))
        assert smooth[0, 1] == pytest.approx(rough[0, 1])
        if shift == 0.25:
            assert abs(rough[0, 0]) > 0.02 * abs(rough[0, 1])  # the corrugation (3.8 %) that smooth walls remove


def test_quasi_compressible_pressure_equation_leaves_a_steady_pressure_unchanged():
    """The quasi-compressibility rho kappa / dt^2 (p - p^k): solving the PPE with it, with p^k = the
    incompressible pressure of a fluid at rest, returns that pressure (no bias at rest), while the
    diagonal term alone (without p^k on the right-hand side) would lower it by tens of per cent."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from workbench.solvers.mps import MPSSolver
    from workbench.solvers.mps.simulation import Simulation

    case = load_case("case1")
    solver = MPSSolver()
    settings = {**solver.default_settings(case), "resolution": 0.012}
    solver.check_settings(case, settings)
    sim = Simulation(case, settings, solver.scheme_for(settings))
    sim.initial_pressure(0.0)
    n_rows = sim.n_rows
    p_rest = sim.p[:n_rows].copy()
    lat, lists = sim.lattice, sim.lists
    div = np.zeros(n_rows)
    body = np.zeros_like(sim.vel)
    body[: sim.n_fluid] = sim.motion.uniform_body_force(0.0)[None, :]
    operators.velocity_divergence(sim.pos, body, lists.short_start, lists.short_nbr, n_rows, lat.re_density,
                                  sim.params.kernel, lat.n0, div)
    b0 = np.where(sim.surface, 0.0, -sim.rho * div)
    coefficient = sim.rho * 1e-7 / 5e-4**2
    ip, ix, d = operators.ppe_matrix(sim.pos, sim.kind, sim.surface, lists.long_start, lists.long_nbr, n_rows,
                                     lat.re_laplacian, sim.params.kernel, lat.laplacian_coefficient, coefficient,
                                     sim.surface_diag)
    A = sp.csr_matrix((d, ix, ip), shape=(n_rows, n_rows))
    b = b0.copy()
    operators.quasi_compressibility_source(p_rest, coefficient, sim.surface, b)
    p_memory = spla.spsolve(A.tocsc(), b)
    p_diagonal_only = spla.spsolve(A.tocsc(), b0)
    scale = p_rest.max()
    assert np.abs(p_memory - p_rest).max() < 2e-3 * scale
    assert p_diagonal_only.max() < 0.9 * scale
    assert not np.any(b[sim.surface])


# ---- the enhanced scheme's operators and the fused sums -------------------------------------------


def _perturbed_block(m: int, amplitude: float, seed: int = 3):
    pos = lattice_block(m)
    rng = np.random.default_rng(seed)
    return np.ascontiguousarray(pos + rng.uniform(-amplitude, amplitude, pos.shape) * L0)


def _corrected_gradient(pos, phi, kernel=NONSINGULAR):
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    kind = np.full(len(pos), FLUID, np.int8)
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    correction = np.empty((len(pos), 2, 2))
    operators.correction_matrices(pos, kind, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel, lat.n0,
                                  True, 0.2, correction)
    g = np.zeros((len(pos), 2))
    operators.gradient_corrected(pos, phi, kind, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel,
                                 lat.n0, True, correction, False, g)
    return g, correction, lat, v


@pytest.mark.parametrize("kernel", KERNELS)
def test_correction_matrix_is_the_identity_inside_a_lattice_and_repairs_the_edges(kernel):
    """Khayyer & Gotoh's C_i: the identity in a full lattice (the corrected gradient is Eq. (3)
    there); at the edges and corners of a block, where Eq. (3) loses up to half of the gradient of
    a linear field, the corrected gradient is still exact."""
    pos = lattice_block(12)
    phi = 3.0 + 120.0 * pos[:, 0] - 45.0 * pos[:, 1]
    g, correction, lat, v = _corrected_gradient(pos, phi, kernel)
    inner = interior(pos, L0, 3)
    np.testing.assert_allclose(correction[inner], np.tile(np.eye(2), (len(inner), 1, 1)), atol=1e-12)
    np.testing.assert_allclose(g, np.tile([120.0, -45.0], (len(pos), 1)), rtol=1e-9)
    plain = np.zeros_like(g)
    operators.gradient_difference(pos, phi, np.full(len(pos), FLUID, np.int8), v.short_start, v.short_nbr, len(pos),
                                  lat.re_density, kernel, lat.n0, False, True, plain)
    top = int(np.argmin(np.hypot(pos[:, 0] - pos[:, 0].mean(), pos[:, 1] - pos[:, 1].max())))
    assert plain[top, 1] == pytest.approx(-45.0 / 2, rel=0.15)  # half a neighbourhood: half the gradient


def test_corrected_gradient_is_exact_on_a_disordered_arrangement_and_exerts_no_force_of_its_own():
    """On particles displaced at random by up to 0.3 l0 the corrected gradient of a linear field is
    exact (first-order consistency), and a constant pressure gives no gradient anywhere (Eq. (4)
    would push every particle: the repulsion proportional to the pressure)."""
    pos = _perturbed_block(14, 0.3)
    phi = -7.0 + 50.0 * pos[:, 0] + 230.0 * pos[:, 1]
    g, correction, lat, v = _corrected_gradient(pos, phi)
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    near_corner = np.min([np.hypot(*(pos - [x, y]).T) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])],
                         axis=0) < 2.5 * L0
    fallback = np.all(np.abs(correction - np.eye(2)) == 0.0, axis=(1, 2)) & ~np.isin(
        np.arange(len(pos)), interior(pos, L0, 3))
    assert not (fallback & ~near_corner).any()  # C_i = I only where a corner leaves too few neighbours
    np.testing.assert_allclose(g[~near_corner], np.tile([50.0, 230.0], (np.count_nonzero(~near_corner), 1)),
                               rtol=1e-8)
    g0, _, _, _ = _corrected_gradient(pos, np.full(len(pos), 2000.0))
    np.testing.assert_allclose(g0, 0.0, atol=1e-9)
    kind = np.full(len(pos), FLUID, np.int8)
    repulsive = np.zeros_like(g)
    operators.gradient_conservative(pos, np.full(len(pos), 2000.0), kind, v.short_start, v.short_nbr, len(pos),
                                    lat.re_density, NONSINGULAR, lat.n0, False, True, repulsive)
    assert np.abs(repulsive[interior(pos, L0, 3)]).max() > 1000.0  # Pa/m: Eq. (4) is not zero here


def test_correction_matrix_falls_back_to_the_identity_for_a_line_of_particles():
    """Neighbours on one line only (a jet one particle wide): M_i is singular across the line, and
    C_i = I instead of an unbounded inverse."""
    pos = np.ascontiguousarray(np.column_stack([np.arange(8) * L0, np.zeros(8)]) + 0.1)
    _, correction, _, _ = _corrected_gradient(pos, np.zeros(8))
    np.testing.assert_allclose(correction, np.tile(np.eye(2), (8, 1, 1)))


@pytest.mark.parametrize("kernel", KERNELS)
def test_number_density_rate_is_the_time_derivative_of_the_number_density(kernel):
    """The HS rate Dn/Dt_i = sum_j dW/dr (r_ij . u_ij) / r_ij equals the central difference of the
    number density (7) when the particles move by +-eps u."""
    lat = lattice_constants(L0, 2.1, 4.0, kernel)
    pos = _perturbed_block(10, 0.2)
    rng = np.random.default_rng(5)
    vel = rng.normal(0.0, 0.1, pos.shape)
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    rate = np.zeros(len(pos))
    operators.number_density_rate(pos, vel, v.short_start, v.short_nbr, len(pos), lat.re_density, kernel, rate)
    eps = 1e-6
    plus, minus = np.zeros(len(pos)), np.zeros(len(pos))
    operators.number_density(np.ascontiguousarray(pos + eps * vel), v.short_start, v.short_nbr, len(pos),
                             lat.re_density, kernel, plus)
    operators.number_density(np.ascontiguousarray(pos - eps * vel), v.short_start, v.short_nbr, len(pos),
                             lat.re_density, kernel, minus)
    np.testing.assert_allclose(rate, (plus - minus) / (2 * eps), rtol=1e-5, atol=1e-6 * np.abs(rate).max())


def test_hs_ecs_source_drives_the_number_density_back_to_n0():
    """b = rho / (n0 dt) (Dn/Dt* + ECS): positive (a pressure) where the fluid is being compressed;
    the ECS terms add to it where the last step compressed a particle already above n0 and vanish
    where n stayed at n0; surface rows are 0; without error compensation only HS is left."""
    n0, rho, dt = 10.0, 1000.0, 1e-3
    rate_star = np.array([0.0, 5.0, 0.0, 0.0, 5.0])
    n_k = np.array([10.0, 10.0, 10.2, 10.0, 10.0])
    n_previous = np.array([10.0, 10.0, 10.1, 10.0, 10.0])
    surface = np.array([False, False, False, False, True])
    b = np.zeros(5)
    operators.ppe_source_hs_ecs(rate_star, n_k, n_previous, 1e-3, n0, rho, dt, surface, True, b)
    assert b[0] == 0.0 and b[3] == 0.0 and b[4] == 0.0
    assert b[1] == pytest.approx(rho / (n0 * dt) * 5.0)
    rate_k = 0.1 / 1e-3
    ecs = abs(0.2 / n0) * rate_k + abs(dt * rate_k / n0) * 0.2 / dt
    assert b[2] == pytest.approx(rho / (n0 * dt) * ecs) and b[2] > 0.0
    hs_only = np.zeros(5)
    operators.ppe_source_hs_ecs(rate_star, n_k, n_previous, 1e-3, n0, rho, dt, surface, False, hs_only)
    assert hs_only[2] == 0.0 and hs_only[1] == b[1]


def test_shifting_vanishes_on_a_lattice_moves_surface_particles_only_along_the_surface_and_spreads_a_crowd():
    lat = lattice_constants(L0, 2.1, 4.0, NONSINGULAR)
    pos = lattice_block(12)
    n = len(pos)
    kind = np.full(n, FLUID, np.int8)
    vel = np.tile([0.3, -0.1], (n, 1))
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    surface = np.any((np.abs(pos - lo) < 1e-12) | (np.abs(pos - hi) < 1e-12), axis=1)
    v = lists_for(pos, n, lat.re_density, lat.re_laplacian)
    shift = np.zeros((n, 2))
    full = np.zeros(n, np.int8)  # every neighbour's whole term
    operators.shifting_displacement(pos, vel, kind, surface, v.short_start, v.short_nbr, n, lat.re_density,
                                    NONSINGULAR, lat.n0, 2.0, L0, 1e-3, 0.0, 0.2, full, shift)
    np.testing.assert_allclose(shift[interior(pos, L0, 3)], 0.0, atol=1e-15)
    top_middle = np.flatnonzero((np.abs(pos[:, 1] - hi[1]) < 1e-12) & (pos[:, 0] > lo[0] + 3.5 * L0)
                                & (pos[:, 0] < hi[0] - 3.5 * L0))
    np.testing.assert_allclose(shift[top_middle], 0.0, atol=1e-15)  # tangential part of a flat edge: 0
    # one interior particle pushed towards its right neighbour is shifted back, to the left
    crowded = pos.copy()
    centre = int(np.argmin(np.hypot(*(pos - pos.mean(axis=0)).T)))
    crowded[centre, 0] += 0.3 * L0
    v = lists_for(crowded, n, lat.re_density, lat.re_laplacian)
    operators.shifting_displacement(crowded, vel, kind, surface, v.short_start, v.short_nbr, n, lat.re_density,
                                    NONSINGULAR, lat.n0, 2.0, L0, 1e-3, 0.0, 0.2, full, shift)
    assert shift[centre, 0] < 0.0
    # at rest nothing moves
    operators.shifting_displacement(crowded, np.zeros_like(vel), kind, surface, v.short_start, v.short_nbr, n,
                                    lat.re_density, NONSINGULAR, lat.n0, 2.0, L0, 1e-3, 0.0, 0.2, full, shift)
    assert not shift.any()


def test_shifting_along_a_wall_keeps_only_the_wall_normal_part_of_the_wall_terms():
    """A fluid row half a spacing off the wall lattice (its particles between two wall particles, one
    spacing above the wall row): with every wall term in full, <grad C> has a tangential part that
    pulls each particle towards the lattice valley, the pull that holds back the mass of the rows
    sliding along a wall (docs/mps.md); with the wall-normal part only (``smooth_wall_axes``) the
    shift is normal to the wall, and its normal part is the same as before."""
    lat = lattice_constants(L0, 2.1, 4.0, NONSINGULAR)
    wall_x = np.arange(14, 27) * L0  # x > 0: away from the tank's side walls, which smooth_wall_axes knows
    walls = np.column_stack([np.tile(wall_x, 3), np.repeat([0.0, -L0, -2 * L0], len(wall_x))])
    fluid = np.column_stack([np.arange(17, 24) * L0 + 0.3 * L0, np.full(7, L0)])
    pos = np.vstack([fluid, walls])
    n = len(fluid)
    kind = np.concatenate([np.full(n, FLUID, np.int8), np.full(len(walls), WALL, np.int8)])
    surface = np.zeros(n, bool)
    vel = np.tile([0.2, 0.0], (len(pos), 1))
    v = lists_for(pos, n, lat.re_density, lat.re_laplacian)
    axis = operators.smooth_wall_axes(pos, kind, 1.0, 1.0, 1e-6 * L0)  # a bottom far from the side walls
    assert np.all(axis[:n] == 0) and np.all(axis[n:] == 2)
    whole, normal = np.zeros((n, 2)), np.zeros((n, 2))
    for wall_axis, out in ((np.zeros(len(pos), np.int8), whole), (axis, normal)):
        operators.shifting_displacement(pos, vel, kind, surface, v.short_start, v.short_nbr, n, lat.re_density,
                                        NONSINGULAR, lat.n0, 2.0, L0, 1e-3, 0.0, 0.2, wall_axis, out)
    middle = 3  # far from the ends of the row
    # the particle sits 0.3 l0 right of a wall particle: the full terms push it on into the valley
    # between two wall particles (0.5 l0), away from the wall particle that crowds it
    assert whole[middle, 0] > 1e-3 * L0
    # with the wall-normal part only, the wall exerts no tangential shift: what is left is the
    # fluid row's own (zero: a uniform row)
    assert abs(normal[middle, 0]) < 1e-12 * L0
    assert normal[middle, 1] == pytest.approx(whole[middle, 1], rel=1e-12)


def test_neighbourhood_sums_match_the_separate_operators():
    """The fused pass of the step gives the same n, |F|, <div u>, Dn/Dt and wet-wall flags as the
    separate operators (to round-off) on a tank with fluid, wall and dummy particles."""
    case = load_case("case1")
    particles = build_particles(case, 0.02)
    rng = np.random.default_rng(2)
    pos = particles.pos.copy()
    pos[: particles.n_fluid] += rng.uniform(-0.2, 0.2, (particles.n_fluid, 2)) * 0.02
    vel = np.zeros_like(pos)
    vel[: particles.n_fluid] = rng.normal(0, 0.2, (particles.n_fluid, 2))
    lat = lattice_constants(0.02, 2.1, 4.0, NONSINGULAR)
    n_rows = particles.n_rows
    v = VerletLists((-0.1, -0.1, 1.3, 0.7), n_rows, particles.n_fluid, lat.re_density, lat.re_laplacian, 0.01)
    v.update(pos)
    args = (pos, v.short_start, v.short_nbr, n_rows, lat.re_density, NONSINGULAR)
    n, norm, div, rate = (np.zeros(n_rows) for _ in range(4))
    wet = np.zeros(n_rows, np.bool_)
    operators.neighbourhood_sums(pos, vel, particles.kind, v.short_start, v.short_nbr, n_rows, lat.re_density,
                                 NONSINGULAR, lat.n0, True, True, True, n, norm, div, rate, wet)
    expected = [np.zeros(n_rows) for _ in range(4)]
    operators.number_density(*args, expected[0])
    operators.surface_vector_norm(*args, lat.n0, expected[1])
    operators.velocity_divergence(pos, vel, v.short_start, v.short_nbr, n_rows, lat.re_density, NONSINGULAR, lat.n0,
                                  expected[2])
    operators.number_density_rate(pos, vel, v.short_start, v.short_nbr, n_rows, lat.re_density, NONSINGULAR,
                                  expected[3])
    for got, want in zip((n, norm, div, rate), expected):
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13 * np.abs(want).max())
    dry_separate = np.zeros(n_rows, np.bool_)
    operators.mark_dry_walls(pos, particles.kind, v.short_start, v.short_nbr, n_rows, lat.re_density, dry_separate)
    dry_fused = np.zeros(n_rows, np.bool_)
    operators.mark_dry_walls_from(particles.kind, wet, dry_fused)
    assert np.array_equal(dry_separate, dry_fused) and dry_fused.any() and not dry_fused.all()


def test_one_list_passes_of_the_enhanced_step_match_the_separate_operators():
    """With the Laplacian's radius that of the number density (mps-enhanced: the HL at 2.1 l0) the step
    fuses (a) n^k with the viscous term and (b) the PPE matrix into the neighbourhood-sums pass (its pair
    weights). Both give the same bits as the separate operators on a disordered tank with fluid, wall,
    dummy and surface particles, the matrix with and without the air-side occupancy."""
    from workbench.solvers.mps.kernels import HIGHER_ORDER

    case = load_case("case1")
    l0 = 0.02
    particles = build_particles(case, l0)
    rng = np.random.default_rng(5)
    pos = particles.pos.copy()
    pos[: particles.n_fluid] += rng.uniform(-0.2, 0.2, (particles.n_fluid, 2)) * l0
    vel = np.zeros_like(pos)
    vel[: particles.n_fluid] = rng.normal(0, 0.2, (particles.n_fluid, 2))
    lat = lattice_constants(l0, 2.1, 2.1, NONSINGULAR, HIGHER_ORDER)
    n_rows, n_fluid, kind = particles.n_rows, particles.n_fluid, particles.kind
    v = VerletLists((-0.1, -0.1, 1.3, 0.7), n_rows, n_fluid, lat.re_density, lat.re_laplacian, 0.5 * l0)
    v.update(pos)
    assert np.array_equal(v.short_nbr, v.long_nbr)
    n, lap = np.zeros(n_rows), np.zeros((n_fluid, 2))
    operators.number_density_and_laplacian_of_vector(pos, vel, v.short_start, v.short_nbr, n_rows, n_fluid,
                                                     lat.re_density, lat.re_laplacian, NONSINGULAR,
                                                     lat.laplacian_coefficient, n, lap, HIGHER_ORDER)
    n_want, lap_want = np.zeros(n_rows), np.zeros((n_fluid, 2))
    operators.number_density(pos, v.short_start, v.short_nbr, n_rows, lat.re_density, NONSINGULAR, n_want)
    operators.laplacian_of_vector(pos, vel, v.long_start, v.long_nbr, n_fluid, lat.re_laplacian, NONSINGULAR,
                                  lat.laplacian_coefficient, lap_want, HIGHER_ORDER)
    assert np.array_equal(n, n_want) and np.array_equal(lap, lap_want)
    sums = [np.zeros(n_rows) for _ in range(4)]
    wet = np.zeros(n_rows, np.bool_)
    weights = np.empty(len(v.short_nbr))
    operators.neighbourhood_sums(pos, vel, kind, v.short_start, v.short_nbr, n_rows, lat.re_density, NONSINGULAR,
                                 lat.n0, True, True, False, *sums, wet, weights, lat.re_laplacian, HIGHER_ORDER)
    surface = sums[0] < 0.9 * lat.n0
    assert surface.any() and not surface.all()
    occupancy = np.full(n_rows, lat.laplacian_weight_sum)
    for full in (None, occupancy):
        fused = operators.ppe_matrix_from_weights(kind, surface, v.short_start, v.short_nbr, n_rows, weights,
                                                  lat.laplacian_coefficient, 0.45, 7.0, full)
        want = operators.ppe_matrix(pos, kind, surface, v.long_start, v.long_nbr, n_rows, lat.re_laplacian,
                                    NONSINGULAR, lat.laplacian_coefficient, 0.45, 7.0, full, HIGHER_ORDER)
        for got, expected in zip(fused, want):
            assert np.array_equal(got, expected)


# ---- the higher-order Laplacian (HL) of Khayyer & Gotoh (2010) -----------------------------------

#: not at a lattice distance sqrt(i^2 + j^2): the HL weight steps at re (the solver refuses those)
HL_RADII = [2.1, 2.3, 2.6, 3.1, 3.9]


def test_higher_order_laplacian_weight_is_the_radial_laplacian_of_the_kernel():
    """w_HL = d2W/dr2 + (1/r) dW/dr: re / r^3 for Eq. (5) (Khayyer & Gotoh's printed weight), and for
    Eq. (6) the same expression by finite differences of W; 0 outside re."""
    from workbench.solvers.mps.kernels import HIGHER_ORDER, laplacian_weights

    re = 2.3
    r = np.linspace(0.5, 2.2, 18)
    np.testing.assert_allclose(laplacian_weights(r, re, KOSHIZUKA, HIGHER_ORDER), re / r**3, rtol=1e-12)
    h = 1e-4
    w = lambda x: kernel_weight(x, re, NONSINGULAR)  # noqa: E731
    radial_laplacian = (w(r + h) - 2 * w(r) + w(r - h)) / h**2 + (w(r + h) - w(r - h)) / (2 * h) / r
    np.testing.assert_allclose(laplacian_weights(r, re, NONSINGULAR, HIGHER_ORDER), radial_laplacian, rtol=1e-5)
    assert laplacian_weights(np.array([re, 3.0]), re, NONSINGULAR, HIGHER_ORDER).tolist() == [0.0, 0.0]


@pytest.mark.parametrize("radius", HL_RADII)
@pytest.mark.parametrize("kernel", KERNELS)
def test_higher_order_laplacian_of_a_quadratic_field_is_exact(kernel, radius):
    """lap (x^2 + y^2) = 4 at every interior particle of a lattice for each radius, and
    lap (x^2, 3 y^2) = (2, 6) in the vector form of the viscous term; the PPE matrix is -HL."""
    import scipy.sparse as sp
    from workbench.solvers.mps.kernels import HIGHER_ORDER

    lat = lattice_constants(L0, 2.1, radius, kernel, HIGHER_ORDER)
    pos = lattice_block(16)
    kind = np.full(len(pos), FLUID, np.int8)
    x, y = pos[:, 0], pos[:, 1]
    v = lists_for(pos, len(pos), lat.re_density, lat.re_laplacian)
    inner = interior(pos, L0, int(np.ceil(radius)) + 1)
    lap = np.zeros(len(pos))
    operators.higher_order_laplacian(pos, x**2 + y**2, kind, v.long_start, v.long_nbr, len(pos), lat.re_laplacian,
                                     kernel, lat.laplacian_coefficient, lap)
    np.testing.assert_allclose(lap[inner], 4.0, rtol=1e-9)
    same = np.zeros(len(pos))
    operators.laplacian_of_scalar(pos, x**2 + y**2, kind, v.long_start, v.long_nbr, len(pos), lat.re_laplacian,
                                  kernel, lat.laplacian_coefficient, same, HIGHER_ORDER)
    np.testing.assert_allclose(same, lap, rtol=1e-12)
    field = np.column_stack([x**2, 3 * y**2])
    lapv = np.zeros((len(pos), 2))
    operators.laplacian_of_vector(pos, field, v.long_start, v.long_nbr, len(pos), lat.re_laplacian, kernel,
                                  lat.laplacian_coefficient, lapv, HIGHER_ORDER)
    np.testing.assert_allclose(lapv[inner], np.tile([2.0, 6.0], (len(inner), 1)), rtol=1e-9)
    surface = np.zeros(len(pos), np.bool_)
    ip, ix, d = operators.ppe_matrix(pos, kind, surface, v.long_start, v.long_nbr, len(pos), lat.re_laplacian, kernel,
                                     lat.laplacian_coefficient, 0.0, 1.0, None, HIGHER_ORDER)
    A = sp.csr_matrix((d, ix, ip), shape=(len(pos), len(pos)))
    np.testing.assert_allclose(A @ (x**2 + y**2), -lap, rtol=1e-9, atol=1e-12)
    assert abs(A - A.T).max() < 1e-9 * abs(A).max()


def test_higher_order_laplacian_with_the_printed_one_over_n0_is_not_consistent():
    """Why the HL is normalised by the lattice (2 D / sum r^2 w_HL) and not by Khayyer & Gotoh's 1 / n0:
    with 1 / n0 and Eq. (5) at re = 2.1 l0, lap (x^2 + y^2) comes out 2.83, not 4."""
    from workbench.solvers.mps.kernels import HIGHER_ORDER

    lat = lattice_constants(L0, 2.1, 2.1, KOSHIZUKA, HIGHER_ORDER)
    printed = lat.laplacian_second_moment / lat.n0_laplacian  # (1 / n0) sum_j r_j^2 re / r_j^3
    assert printed == pytest.approx(2.835, abs=0.001)
    assert lat.laplacian_coefficient * lat.laplacian_second_moment == pytest.approx(4.0)


def test_corrected_gradient_in_one_pass_gives_the_same_bits_as_the_two_operators():
    """The fused pass (C_i and the corrected gradient together, what the step runs) against
    correction_matrices + gradient_corrected on a disordered block with a free edge, and with a
    nearly singular neighbourhood (C_i = I) at a lone particle."""
    pos = _perturbed_block(14, 0.2)
    pos = np.ascontiguousarray(np.vstack([pos, [[0.1 + 0.16, 0.1 + 0.02]]]))  # a splash particle off the edge
    phi = np.sin(40 * pos[:, 0]) + pos[:, 1] ** 2
    separate, _, lat, v = _corrected_gradient(pos, phi)
    kind = np.full(len(pos), FLUID, np.int8)
    fused = np.zeros((len(pos), 2))
    operators.gradient_corrected_in_one_pass(pos, phi, kind, v.short_start, v.short_nbr, len(pos), lat.re_density,
                                             NONSINGULAR, lat.n0, True, 0.2, fused)
    assert np.array_equal(fused, separate)


def test_the_laplacian_settings_are_checked_and_the_paper_schemes_keep_eq8_at_4_l0():
    from workbench.errors import InputError
    from workbench.solvers.registry import get_solver

    case = load_case("case1")
    for name in ("mps", "mps-traditional"):
        settings = get_solver(name).resolve_settings(case, {}, "default")
        assert (settings["laplacian"], settings["re_laplacian"]) == ("eq8", 4.0)
    enhanced = get_solver("mps-enhanced")
    settings = enhanced.resolve_settings(case, {}, "default")
    assert (settings["laplacian"], settings["re_laplacian"]) == ("hl", 2.1)
    for bad in ({"laplacian": "hl2"}, {"re_laplacian": 4.0}, {"re_laplacian": 2.236068}):
        with pytest.raises(InputError):
            enhanced.resolve_settings(case, bad, "default")


@pytest.mark.parametrize("method", ["rs", "sa"])
def test_pressure_solve_converges_with_either_multigrid_and_leaves_the_matrix_as_given(method):
    """The PPE's CG + V-cycle (ppe.PressureSolver) on a known SPD M-matrix, the 5-point Laplacian of
    a 40 x 40 grid with Dirichlet walls, each row's diagonal first as the sweeps need: the solution of
    A p = b to the tolerance, in few iterations, with either multigrid set-up, and the matrix's
    arrays untouched (smoothed aggregation used to sort them in place: the diagonals moved and every
    V-cycle gave NaN)."""
    import scipy.sparse as sp

    from workbench.solvers.mps import ppe

    m = 40
    one_d = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    laplacian = sp.kronsum(one_d, one_d).tocsr()
    matrix = ppe._csr_arrays(laplacian, diagonal_first=True)
    given = [a.copy() for a in matrix]
    exact = np.sin(np.linspace(0.0, 3.0, m * m)) + 1.0
    b = laplacian @ exact
    solver = ppe.PressureSolver(tol=1e-10, method=method)
    p, ok = solver.solve(matrix, b, np.zeros_like(b))
    assert ok and solver.stats.last_iterations <= 30, solver.stats.last_iterations
    np.testing.assert_allclose(p, exact, rtol=0, atol=1e-7 * np.abs(exact).max())
    for before, after in zip(given, matrix):
        np.testing.assert_array_equal(before, after)
