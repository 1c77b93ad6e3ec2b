"""The MPS particle operators as compiled loops (numba, cache=True), one function per model.

Every loop runs over the rows i < ``n_rows`` of a CSR neighbour list (start, nbr) and looks at the
neighbours within the operator's radius ``re`` (the lists are longer by a Verlet skin). Particle
kinds: FLUID = 0, WALL = 1, DUMMY = 2. Wall and dummy particles are at rest in the tank frame
(their velocity entries are zero). ``DIM`` = D = 2 (plane flow).

Equation numbers without a source are those of Zhang, Wan & Hino (2014); the operators of the
enhanced scheme name their source paper on the definition line (docs/mps.md, "mps-enhanced").
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import EQ8, HIGHER_ORDER, laplacian_weight, weight, weight_derivative

FLUID, WALL, DUMMY = 0, 1, 2
DIM = 2.0


@njit(cache=True, parallel=True)
def number_density(pos, start, nbr, n_rows, re, kernel, out):  # Eq. (7)
    """n_i = sum_j W(|r_j - r_i|) over every neighbour (fluid, wall and dummy)."""
    for i in prange(n_rows):
        s = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            s += weight(np.sqrt(dx * dx + dy * dy), re, kernel)
        out[i] = s


@njit(cache=True, parallel=True)
def surface_vector_norm(pos, start, nbr, n_rows, re, kernel, n0, out):  # Eq. (13)
    """|F_i|, F_i = D / n0 sum_j (r_i - r_j) / |r_i - r_j| W: the asymmetry of the neighbourhood."""
    for i in prange(n_rows):
        fx = 0.0
        fy = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            r = np.sqrt(dx * dx + dy * dy)
            if r < re and r > 0.0:
                w = weight(r, re, kernel) / r
                fx += dx * w
                fy += dy * w
        out[i] = DIM / n0 * np.sqrt(fx * fx + fy * fy)


@njit(cache=True, parallel=True)
def velocity_divergence(pos, vel, start, nbr, n_rows, re, kernel, n0, out):
    """MPS divergence model <div u>_i = D / n0 sum_j (u_j - u_i) . (r_j - r_i) / r^2 W (for Eq. (11))."""
    for i in prange(n_rows):
        s = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < re * re and r2 > 0.0:
                w = weight(np.sqrt(r2), re, kernel)
                s += ((vel[j, 0] - vel[i, 0]) * dx + (vel[j, 1] - vel[i, 1]) * dy) / r2 * w
        out[i] = DIM / n0 * s


@njit(cache=True, parallel=True)
def neighbourhood_sums(pos, vel, kind, start, nbr, n_rows, re, kernel, n0, with_surface_vector, with_divergence,
                       with_rate, n_out, surface_norm_out, divergence_out, rate_out, wet_out, pair_weights_out=None,
                       re_laplacian=0.0, laplacian=EQ8, surface_vector_out=None):
    """One pass over the short list for what the step needs at the temporary positions:
    the number density n (Eq. (7)), |F| (Eq. (13)), the divergence <div u> and the number-density
    rate Dn/Dt (HS) when asked for, and whether a row has a fluid neighbour within re. Each sum is
    the same expression, over the same neighbours in the same order, as the separate operators
    (number_density, surface_vector_norm, velocity_divergence, number_density_rate,
    mark_dry_walls): the results are identical (tests/test_mps_operators.py).

    With ``pair_weights_out`` (one entry per list entry; the enhanced scheme, whose Laplacian list
    is this list) it also keeps each pair's Laplacian weight at these positions (Eq. (8) or the HL,
    ``laplacian``, within ``re_laplacian``; -1 beyond it), what :func:`ppe_matrix_from_weights`
    assembles the PPE from without a second pass over the positions. With ``surface_vector_out``
    (and ``with_surface_vector``) it keeps the sum of Eq. (13) itself, sum_j (r_i - r_j) W / r, whose
    direction is the outward normal (:func:`surface_dirichlet_values_from_sums`)."""
    for i in prange(n_rows):
        n = 0.0
        fx = 0.0
        fy = 0.0
        divergence = 0.0
        rate = 0.0
        wet = False
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            r = np.sqrt(r2)
            w = weight(r, re, kernel)
            n += w
            if pair_weights_out is not None:
                pair_weights_out[k] = laplacian_weight(r, re_laplacian, kernel, laplacian) if r < re_laplacian else -1.0
            if r2 < re * re and r2 > 0.0:
                if kind[j] == FLUID:
                    wet = True
                if with_surface_vector:
                    c = w / r
                    fx -= dx * c
                    fy -= dy * c
                du = vel[j, 0] - vel[i, 0]
                dv = vel[j, 1] - vel[i, 1]
                if with_divergence:
                    divergence += (du * dx + dv * dy) / r2 * w
                if with_rate:
                    rate += weight_derivative(r, re, kernel) * (du * dx + dv * dy) / r
        n_out[i] = n
        if with_surface_vector:
            surface_norm_out[i] = DIM / n0 * np.sqrt(fx * fx + fy * fy)
            if surface_vector_out is not None:
                surface_vector_out[i, 0] = fx
                surface_vector_out[i, 1] = fy
        if with_divergence:
            divergence_out[i] = DIM / n0 * divergence
        if with_rate:
            rate_out[i] = rate
        wet_out[i] = wet


@njit(cache=True)
def mark_dry_walls_from(kind, wet, surface):
    """Wall rows without a fluid particle within re (``wet`` from :func:`neighbourhood_sums`) are
    surface particles (p = 0): they lie in air."""
    for i in range(surface.shape[0]):
        if kind[i] == WALL and not wet[i]:
            surface[i] = True


@njit(cache=True, parallel=True)
def laplacian_of_vector(pos, field, start, nbr, n_rows, re_laplacian, kernel, coefficient, out,
                        laplacian=EQ8):  # Eq. (8); Khayyer & Gotoh (2010) HL
    """<lap phi>_i = c sum_j (phi_j - phi_i) w(r_ij): Eq. (8) with w = W and c = 2 D / (n0 lambda), or
    the HL with w = d2W/dr2 + (1/r) dW/dr and c = 2 D / sum r^2 w_HL (``laplacian``,
    :func:`workbench.solvers.mps.kernels.laplacian_weight`; ``coefficient`` = c)."""
    for i in prange(n_rows):
        sx = 0.0
        sy = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            w = laplacian_weight(np.sqrt(dx * dx + dy * dy), re_laplacian, kernel, laplacian)
            sx += (field[j, 0] - field[i, 0]) * w
            sy += (field[j, 1] - field[i, 1]) * w
        out[i, 0] = coefficient * sx
        out[i, 1] = coefficient * sy


@njit(cache=True, parallel=True)
def number_density_and_laplacian_of_vector(pos, field, start, nbr, n_rows, n_fluid, re, re_laplacian, kernel,
                                           coefficient, n_out, laplacian_out,
                                           laplacian=EQ8):  # Eq. (7); Eq. (8) / Khayyer & Gotoh (2010) HL
    """:func:`number_density` over rows i < ``n_rows`` and :func:`laplacian_of_vector` over the fluid rows
    i < ``n_fluid``, in one pass over one list: for a scheme whose Laplacian radius is that of the number
    density (``mps-enhanced``: the HL at 2.1 l0) the short and the long list are the same list, and
    both sums of the explicit stage read the same neighbours at the same positions r^k. Every term is
    the same expression in the same order as in the two separate operators, so the results are the
    same to the last bit (tests/test_mps_operators.py); it saves one pass over the list per step."""
    for i in prange(n_rows):
        n = 0.0
        sx = 0.0
        sy = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r = np.sqrt(dx * dx + dy * dy)
            n += weight(r, re, kernel)
            if i < n_fluid:
                w = laplacian_weight(r, re_laplacian, kernel, laplacian)
                sx += (field[j, 0] - field[i, 0]) * w
                sy += (field[j, 1] - field[i, 1]) * w
        n_out[i] = n
        if i < n_fluid:
            laplacian_out[i, 0] = coefficient * sx
            laplacian_out[i, 1] = coefficient * sy


@njit(cache=True, parallel=True)
def laplacian_of_scalar(pos, phi, kind, start, nbr, n_rows, re_laplacian, kernel, coefficient, out,
                        laplacian=EQ8):  # Eq. (8); Khayyer & Gotoh (2010) HL
    """Eq. (8) (or the HL, ``laplacian``) for a scalar over non-dummy neighbours (what the pressure
    equation discretises)."""
    for i in prange(n_rows):
        s = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == DUMMY:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            s += (phi[j] - phi[i]) * laplacian_weight(np.sqrt(dx * dx + dy * dy), re_laplacian, kernel, laplacian)
        out[i] = coefficient * s


@njit(cache=True)
def higher_order_laplacian(pos, phi, kind, start, nbr, n_rows, re, kernel, coefficient,
                           out):  # Khayyer & Gotoh (2010) HL: <lap p>_i = c sum_j (p_j - p_i) (d2W/dr2 + (1/r) dW/dr)
    """The higher-order Laplacian (HL) of Khayyer & Gotoh (2010), Appl. Ocean Res. 32, 124-131, in 2-D,
    over non-dummy neighbours within re: for the kernel Eq. (5) the weight is re / r^3
    (:func:`workbench.solvers.mps.kernels.laplacian_weight_higher_order` derives it for both kernels).
    ``coefficient`` c = 2 D / sum_j r_j^2 w_HL over the lattice (LatticeConstants.laplacian_coefficient).
    It is the one neighbour sum of :func:`laplacian_of_scalar` with the HL weight; the PPE matrix of
    the enhanced scheme is -c times this stencil (``ppe_matrix(laplacian=HIGHER_ORDER)``;
    tests/test_mps_operators.py checks that they agree)."""
    laplacian_of_scalar(pos, phi, kind, start, nbr, n_rows, re, kernel, coefficient, out, HIGHER_ORDER)


@njit(cache=True)
def _pair_gradient_sum(pos, phi, kind, start, nbr, i, offset, re, kernel, include_dummy, wall_axis):
    """sum_j (phi_j + offset) / r^2 (r_j - r_i) W(r) over i's neighbours within re: the common sum of
    Eqs. (3) (offset = -phi_i or -min) and (4) (offset = +phi_i). A wall or dummy neighbour with
    ``wall_axis`` 1 (2) adds only its x (y) component."""
    gx = 0.0
    gy = 0.0
    for k in range(start[i], start[i + 1]):
        j = nbr[k]
        if kind[j] == DUMMY and not include_dummy:
            continue
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        r2 = dx * dx + dy * dy
        if r2 < re * re and r2 > 0.0:
            c = (phi[j] + offset) / r2 * weight(np.sqrt(r2), re, kernel)
            ax = 0
            if wall_axis is not None:
                ax = wall_axis[j]
            if ax != 2:
                gx += c * dx
            if ax != 1:
                gy += c * dy
    return gx, gy


@njit(cache=True)
def _neighbourhood_minimum(pos, phi, kind, start, nbr, i, re, include_dummy):
    """min of phi over i and its neighbours within re (the reference pressure p_hat_i of
    Koshizuka & Oka's stabilised Eq. (3))."""
    ref = phi[i]
    for k in range(start[i], start[i + 1]):
        j = nbr[k]
        if kind[j] == DUMMY and not include_dummy:
            continue
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        if dx * dx + dy * dy < re * re:
            ref = min(ref, phi[j])
    return ref


@njit(cache=True, parallel=True)
def gradient_difference(pos, phi, kind, start, nbr, n_rows, re, kernel, n0, use_min, include_dummy, out,
                        wall_axis=None):  # Eq. (3)
    """<grad phi>_i = D / n0 sum_j (phi_j - phi_i) / r^2 (r_j - r_i) W over fluid and wall neighbours
    (and dummy ones with ``include_dummy``, which then need a pressure).

    With ``use_min`` phi_i is replaced by the minimum over i and its neighbours (Koshizuka & Oka's
    stabilised form, always repulsive); without it this is Eq. (3) as printed.
    """
    for i in prange(n_rows):
        ref = phi[i]
        if use_min:
            ref = _neighbourhood_minimum(pos, phi, kind, start, nbr, i, re, include_dummy)
        gx, gy = _pair_gradient_sum(pos, phi, kind, start, nbr, i, -ref, re, kernel, include_dummy, wall_axis)
        out[i, 0] = DIM / n0 * gx
        out[i, 1] = DIM / n0 * gy


@njit(cache=True, parallel=True)
def gradient_conservative(pos, phi, kind, start, nbr, n_rows, re, kernel, n0, use_min, include_dummy, out,
                          wall_axis=None):  # Eq. (4)
    """<grad phi>_i = D / n0 sum_j (phi_j + phi_i) / r^2 (r_j - r_i) W: pairwise symmetric, repulsive.

    With ``use_min`` both pressures are taken relative to the neighbourhood minimum p_hat_i:
    sum_j (phi_j + phi_i - 2 p_hat_i) ..., still repulsive (every term >= 0), the same gradient for
    a linear field, but the repulsion is set by the pressure differences within re instead of the
    pressure itself (see docs/mps.md, the free-sloshing period).

    Over fluid and wall neighbours, and dummy ones with ``include_dummy``: without them the phi_i
    sum is lopsided next to a wall (the dummy row 2 l0 behind the first fluid row is missing) and
    pushes the first fluid rows into the wall even at rest.

    ``wall_axis`` (optional, per particle: 0 = both components, 1 = x only, 2 = y only) keeps only
    the wall-normal part of a wall or dummy neighbour's term (:func:`smooth_wall_axes`).
    """
    for i in prange(n_rows):
        offset = phi[i]
        if use_min:
            offset = phi[i] - 2.0 * _neighbourhood_minimum(pos, phi, kind, start, nbr, i, re, include_dummy)
        gx, gy = _pair_gradient_sum(pos, phi, kind, start, nbr, i, offset, re, kernel, include_dummy, wall_axis)
        out[i, 0] = DIM / n0 * gx
        out[i, 1] = DIM / n0 * gy


@njit(cache=True)
def ppe_matrix(pos, kind, surface, start, nbr, n_rows, re_laplacian, kernel, coefficient, diag_extra, surface_diag,
               full_occupancy=None, laplacian=EQ8):  # Eq. (8); Khayyer & Gotoh (2010) HL
    """CSR of A = -<lap>, Eq. (8) (or the HL with ``laplacian``, the same stencil with the HL weight),
    over fluid and wall rows (dummy particles do not enter).

    Row i of a surface particle is ``surface_diag`` on the diagonal (p_i = 0, Dirichlet); a surface
    neighbour j adds to the diagonal only. ``diag_extra`` = rho kappa / dt^2 is the weak
    compressibility that keeps A regular. A is symmetric positive definite and keeps the same
    size (and meaning of each index) from step to step, so an old multigrid set-up still fits.
    The diagonal is the first entry of every row (the solver's sweeps rely on it).

    ``full_occupancy`` (the enhanced scheme; per row) completes a row's stencil on its air side: the
    weight sum ``full_occupancy[i]`` of a full tank (the fluid lattice filling the whole tank, the
    walls and the dummies) minus the weight sum of the particles actually there is taken as
    neighbours at p = 0, and adds to the diagonal only. Without it the truncated stencil of the
    rows just below the free surface leaves a pressure that is not linear there (at rest the last
    interval carries twice the hydrostatic slope; docs/mps.md, mps-enhanced).

    One serial pass: the rows have different lengths, and numba's parallel loop with a running
    write position took 3.3 times as long as this on one thread (7.4 against 2.2 ms at 6 mm)."""
    capacity = start[n_rows] + n_rows
    indptr = np.zeros(n_rows + 1, np.int64)
    indices = np.empty(capacity, np.int32)
    data = np.empty(capacity, np.float64)
    m = 0
    for i in range(n_rows):
        diagonal = m
        indices[diagonal] = i
        m += 1
        if surface[i]:
            data[diagonal] = surface_diag
            indptr[i + 1] = m
            continue
        diag = diag_extra
        occupied = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == DUMMY:
                if full_occupancy is not None:
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    occupied += laplacian_weight(np.sqrt(dx * dx + dy * dy), re_laplacian, kernel, laplacian)
                continue
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r = np.sqrt(dx * dx + dy * dy)
            if r >= re_laplacian:
                continue
            w = laplacian_weight(r, re_laplacian, kernel, laplacian)
            occupied += w
            w *= coefficient
            diag += w
            if not surface[j]:
                indices[m] = j
                data[m] = -w
                m += 1
        if full_occupancy is not None and occupied < full_occupancy[i]:
            diag += coefficient * (full_occupancy[i] - occupied)
        data[diagonal] = diag
        indptr[i + 1] = m
    return indptr, indices[:m].copy(), data[:m].copy()


@njit(cache=True)
def ppe_matrix_from_weights(kind, surface, start, nbr, n_rows, pair_weights, coefficient, diag_extra, surface_diag,
                            full_occupancy=None):  # Eq. (8); Khayyer & Gotoh (2010) HL
    """:func:`ppe_matrix` from the pair weights that :func:`neighbourhood_sums` kept at the same positions
    (``pair_weights[k]``: the Laplacian weight of list entry k, -1 beyond the Laplacian's radius): the
    same rows, entries and sums in the same order, so the same matrix to the last bit
    (tests/test_mps_operators.py), without the positions, the square roots and the kernel."""
    capacity = start[n_rows] + n_rows
    indptr = np.zeros(n_rows + 1, np.int64)
    indices = np.empty(capacity, np.int32)
    data = np.empty(capacity, np.float64)
    m = 0
    for i in range(n_rows):
        diagonal = m
        indices[diagonal] = i
        m += 1
        if surface[i]:
            data[diagonal] = surface_diag
            indptr[i + 1] = m
            continue
        diag = diag_extra
        occupied = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            w = pair_weights[k]
            if kind[j] == DUMMY:
                if full_occupancy is not None and w >= 0.0:
                    occupied += w
                continue
            if w < 0.0:
                continue
            occupied += w
            w *= coefficient
            diag += w
            if not surface[j]:
                indices[m] = j
                data[m] = -w
                m += 1
        if full_occupancy is not None and occupied < full_occupancy[i]:
            diag += coefficient * (full_occupancy[i] - occupied)
        data[diagonal] = diag
        indptr[i + 1] = m
    return indptr, indices[:m].copy(), data[:m].copy()


def smooth_wall_axes(pos, kind, length, height, tol):
    """Per particle: 0 for fluid particles and for wall/dummy particles in a tank corner, 1 for those
    of a side wall (x <= 0 or x >= L: their term keeps only its x component), 2 for those of the
    bottom or the ceiling (keeps only y). Set-up helper (NumPy), not a step operator.

    Why: with the repulsive Eq. (4) a fluid particle pressed against the wall lattice with a force
    ~ (p_i + p_j) sits in the valleys between wall particles; the tangential components of the wall
    terms, which cancel on average along a flat wall, then act as a corrugation that holds the
    bottom layer like a spring and rubs it (on case1's free sloshing at 10 mm, removing it
    lengthened the mode-1 period from 1.6 s to 1.73 s, linear 2.248 s, and slowed its decay).
    Keeping only the wall-normal part makes the discrete wall flat (free slip, as the continuous
    wall of Eq. (2) without a wall shear model)."""
    x, y = pos[:, 0], pos[:, 1]
    side = (x < tol) | (x > length - tol)
    floor = (y < tol) | (y > height - tol)
    axis = np.zeros(len(kind), np.int8)
    solid = kind != FLUID
    axis[solid & side & ~floor] = 1
    axis[solid & floor & ~side] = 2
    return axis


@njit(cache=True)
def ppe_source_density(n_star, n0, rho, dt, relaxation, surface, out):  # Eq. (10)
    """Right-hand side of A p = b for lap p = -relaxation rho / dt^2 (n* - n0) / n0 (relaxation 1 = as printed)."""
    c = relaxation * rho / (dt * dt)
    for i in range(out.shape[0]):
        out[i] = 0.0 if surface[i] else c * (n_star[i] - n0) / n0


@njit(cache=True)
def ppe_source_mixed(div_star, n_k, n0, rho, dt, gamma, surface, out):  # Eq. (11)
    """Right-hand side for lap p = (1 - gamma) rho / dt div u* - gamma rho / dt^2 (n^k - n0) / n0."""
    for i in range(out.shape[0]):
        if surface[i]:
            out[i] = 0.0
        else:
            out[i] = -(1.0 - gamma) * rho / dt * div_star[i] + gamma * rho / (dt * dt) * (n_k[i] - n0) / n0


@njit(cache=True)
def quasi_compressibility_source(p_previous, coefficient, surface, out):
    """Add rho kappa / dt^2 p^k (``coefficient`` = rho kappa / dt^2) to the right-hand side of the rows
    that are not surface rows: with the same coefficient on A's diagonal this is the PPE of
    Tanaka & Masunaga's quasi-compressibility, div u = -kappa (p - p^k) / dt, which leaves a
    pressure that does not change from step to step (a fluid at rest) as it is."""
    for i in range(out.shape[0]):
        if not surface[i]:
            out[i] += coefficient * p_previous[i]


@njit(cache=True)
def surface_by_density(n_star, n0, beta, out):  # Eq. (12)
    """Surface where n* < beta n0."""
    for i in range(out.shape[0]):
        out[i] = n_star[i] < beta * n0


@njit(cache=True)
def surface_by_asymmetry(n_star, f_norm, n0, f0, alpha, low, high, out):  # Eqs. (13)-(14)
    """Surface where |F| > alpha |F|0, judged only for low n0 <= n* <= high n0 (below: surface, above: not)."""
    for i in range(out.shape[0]):
        n = n_star[i]
        if n < low * n0:
            out[i] = True
        elif n > high * n0:
            out[i] = False
        else:
            out[i] = f_norm[i] > alpha * f0


@njit(cache=True, parallel=True)
def mark_dry_walls(pos, kind, start, nbr, n_rows, re, surface):
    """Wall rows without a fluid particle within re are surface particles (p = 0): they lie in air."""
    for i in prange(n_rows):
        if kind[i] != WALL or surface[i]:
            continue
        wet = False
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == FLUID:
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                if dx * dx + dy * dy < re * re:
                    wet = True
                    break
        surface[i] = not wet


@njit(cache=True, parallel=True)
def mark_walls_above_the_water(pos, kind, start, nbr, n_rows, re, surface):
    """Wall rows whose fluid neighbours within re are all surface particles are surface particles
    too (p = 0): a wall particle that only touches the free surface stands in air, above the water
    line (the enhanced scheme; the paper's schemes keep such wall particles in the PPE, see
    :func:`mark_dry_walls`). Reads the fluid rows' flags, writes only wall rows."""
    for i in prange(n_rows):
        if kind[i] != WALL or surface[i]:
            continue
        submerged = False
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == FLUID and not surface[j]:
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                if dx * dx + dy * dy < re * re:
                    submerged = True
                    break
        if not submerged:
            surface[i] = True


@njit(cache=True, parallel=True)
def collision_velocity_change(pos, vel, kind, start, nbr, n_fluid, distance, restitution, dv):
    """The usual MPS collision: a fluid pair closer than ``distance`` that still approaches loses
    (1 + e) of its normal relative velocity (shared equally between two fluid particles; taken
    wholly by the fluid particle against a wall or dummy particle). Jacobi form: every pair is
    judged on the velocities before the collisions, so the result does not depend on the order.
    Returns the number of colliding pairs seen from the fluid side.

    One parallel region: the count is a scalar reduction of the loop. (It was an array of counts,
    zeroed and summed: numba made those two more parallel regions, and under the passive OpenMP wait
    policy each region wakes the threads again, which made this kernel slower on two threads than on
    one; docs/mps.md, "Speed, issue 25, fourth part".)"""
    hits = 0
    d2 = distance * distance
    for i in prange(n_fluid):
        ax = 0.0
        ay = 0.0
        seen = 0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            if r2 >= d2 or r2 == 0.0:
                continue
            r = np.sqrt(r2)
            nx = dx / r
            ny = dy / r
            vn = (vel[i, 0] - vel[j, 0]) * nx + (vel[i, 1] - vel[j, 1]) * ny
            if vn <= 0.0:
                continue
            share = 0.5 * (1.0 + restitution) if kind[j] == FLUID else (1.0 + restitution)
            ax -= share * vn * nx
            ay -= share * vn * ny
            seen += 1
        dv[i, 0] = ax
        dv[i, 1] = ay
        hits += seen
    return hits


# ---- bookkeeping of the step (no model: the time-step rule's speeds, the state check, dummy pressure) --


@njit(cache=True)
def explicit_update(pos, vel, n_fluid, force, viscous, nu, dt):
    """u* = u + dt (f + nu <lap u>), r* = r + dt u* on the fluid particles, in place (step 1 of the
    module docstring of ``simulation``). ``force`` has one row for a uniform body force, else one per
    fluid particle; ``viscous`` is ignored for ``nu`` = 0. The NumPy expressions it replaces term by
    term in the same order (the same bits): four array temporaries a step fewer."""
    per_particle = force.shape[0] > 1
    for i in range(n_fluid):
        row = i if per_particle else 0
        for d in range(2):
            a = force[row, d] + nu * viscous[i, d] if nu > 0.0 else force[row, d]
            vel[i, d] += dt * a
            pos[i, d] += dt * vel[i, d]


@njit(cache=True)
def pressure_correction(pos, vel, gradient, n_fluid, dt, rho):
    """u = u* - dt / rho <grad p>, r = r* + dt (u - u*) on the fluid particles, in place (step 4);
    returns max |<grad p>| / rho, the pressure acceleration the time-step rule reads. The NumPy
    expressions it replaces term by term (the same bits)."""
    scale = -dt / rho
    largest = 0.0
    for i in range(n_fluid):
        gx = gradient[i, 0]
        gy = gradient[i, 1]
        square = gx**2 + gy**2
        if square > largest:
            largest = square
        dux = scale * gx
        duy = scale * gy
        vel[i, 0] += dux
        vel[i, 1] += duy
        pos[i, 0] += dt * dux
        pos[i, 1] += dt * duy
    return np.sqrt(largest) / rho


@njit(cache=True)
def fluid_speeds(vel, n_fluid, out):
    """|u_i| of the fluid particles, sqrt(u^2 + v^2) (the same bits as NumPy's row sums); returns the
    largest (what the Courant rule of the time step reads)."""
    largest = 0.0
    for i in range(n_fluid):
        s = np.sqrt(vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1])
        out[i] = s
        if s > largest:
            largest = s
    return largest


@njit(cache=True)
def state_problems(pos, vel, p, n_fluid, x0, y0, x1, y1):
    """(fluid particles with a non-finite position or velocity, whether any pressure is non-finite,
    fluid particles outside [x0, x1] x [y0, y1], the first of them or -1): the per-step check in one pass."""
    bad = 0
    for i in range(n_fluid):
        if not (np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1]) and np.isfinite(vel[i, 0])
                and np.isfinite(vel[i, 1])):
            bad += 1
    bad_pressure = False
    for i in range(p.shape[0]):
        if not np.isfinite(p[i]):
            bad_pressure = True
            break
    out = 0
    first = -1
    for i in range(n_fluid):
        if pos[i, 0] < x0 or pos[i, 0] > x1 or pos[i, 1] < y0 or pos[i, 1] > y1:
            if first < 0:
                first = i
            out += 1
    return bad, bad_pressure, out, first


@njit(cache=True)
def extrapolate_dummy_pressure(pos, p, surface, dummy_idx, dummy_wall, force, rho):
    """p_d = max(p_w + rho f . (r_d - r_w), 0) behind a wet wall particle w, 0 behind a dry one
    (``force``: one row for a uniform body force, else one per dummy particle); the NumPy expression
    of :meth:`Simulation.dummy_pressure` term by term, in one loop."""
    uniform = force.shape[0] == 1
    for m in range(dummy_idx.shape[0]):
        d = dummy_idx[m]
        w = dummy_wall[m]
        f = 0 if uniform else m
        dp = rho * ((pos[d, 0] - pos[w, 0]) * force[f, 0] + (pos[d, 1] - pos[w, 1]) * force[f, 1])
        p[d] = max(p[w] + dp, 0.0) if not surface[w] else 0.0


# ---- the enhanced scheme (docs/mps.md, "mps-enhanced": every formula with its source) ---------------


@njit(cache=True, inline="always")
def _corrective_inverse(mxx, mxy, myy, n0, min_eigenvalue):
    """(C_xx, C_xy, C_yy) of C_i = M_i^-1 from the raw sums of M_i (before the D / n0 factor); the
    identity where M_i's smaller eigenvalue is below ``min_eigenvalue`` (see :func:`correction_matrices`)."""
    scale = DIM / n0
    mxx *= scale
    mxy *= scale
    myy *= scale
    half_trace = 0.5 * (mxx + myy)
    smallest = half_trace - np.sqrt(0.25 * (mxx - myy) ** 2 + mxy * mxy)
    det = mxx * myy - mxy * mxy
    if smallest < min_eigenvalue or det <= 0.0:
        return 1.0, 0.0, 1.0
    return myy / det, -mxy / det, mxx / det


@njit(cache=True, parallel=True)
def correction_matrices(pos, kind, start, nbr, n_rows, re, kernel, n0, include_dummy, min_eigenvalue,
                        out):  # Khayyer & Gotoh (2011), the corrective matrix C_i
    """C_i = [(D / n0) sum_j W r_ij (x) r_ij / |r_ij|^2]^-1 over the neighbours the gradient sums
    over (fluid, wall, and dummy ones with ``include_dummy``), r_ij = r_j - r_i.

    The bracket M_i is the identity on a full square lattice (so C_i = I there and the corrected
    gradient is the plain one); it is ~I/2 at a straight free surface, where C_i restores the
    missing half of the neighbourhood. Where M_i is nearly singular (its smaller eigenvalue below
    ``min_eigenvalue``, e.g. a splash particle with neighbours on one line only) C_i = I: an inverse
    there would amplify noise without bound."""
    for i in prange(n_rows):
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == DUMMY and not include_dummy:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < re * re and r2 > 0.0:
                c = weight(np.sqrt(r2), re, kernel) / r2
                mxx += c * dx * dx
                mxy += c * dx * dy
                myy += c * dy * dy
        c00, c01, c11 = _corrective_inverse(mxx, mxy, myy, n0, min_eigenvalue)
        out[i, 0, 0] = c00
        out[i, 0, 1] = c01
        out[i, 1, 0] = c01
        out[i, 1, 1] = c11


@njit(cache=True, parallel=True)
def gradient_corrected(pos, phi, kind, start, nbr, n_rows, re, kernel, n0, include_dummy, correction, use_min,
                       out):  # Khayyer & Gotoh (2011), first-order corrected gradient
    """<grad phi>_i = (D / n0) sum_j (phi_j - phi_i) / |r_ij|^2 C_i r_ij W: exact for a linear field
    on any arrangement of neighbours (C_i from :func:`correction_matrices`), zero for a constant
    one. Unlike Eq. (4) it exerts no force of its own: the repulsion that is proportional to the
    absolute pressure (the cause of the too-fast sloshing of the present scheme) is absent.

    With ``use_min`` phi_i is replaced by the neighbourhood minimum p_hat_i (Koshizuka & Oka's
    reference; with the correction this is the form Khayyer & Gotoh corrected): every pair then
    repels with phi_j - p_hat_i >= 0, a background of the order of the pressure differences within
    re, still exact for a linear field up to that background."""
    for i in prange(n_rows):
        reference = phi[i]
        if use_min:
            reference = _neighbourhood_minimum(pos, phi, kind, start, nbr, i, re, include_dummy)
        # the sum of Eq. (3) with phi_i (or p_hat_i) as the reference, every neighbour in full
        gx, gy = _pair_gradient_sum(pos, phi, kind, start, nbr, i, -reference, re, kernel, include_dummy, None)
        gx *= DIM / n0
        gy *= DIM / n0
        out[i, 0] = correction[i, 0, 0] * gx + correction[i, 0, 1] * gy
        out[i, 1] = correction[i, 1, 0] * gx + correction[i, 1, 1] * gy


@njit(cache=True, parallel=True)
def gradient_corrected_in_one_pass(pos, phi, kind, start, nbr, n_rows, re, kernel, n0, include_dummy, min_eigenvalue,
                                   out):  # Khayyer & Gotoh (2011), corrected gradient and its C_i in one pass
    """:func:`correction_matrices` and :func:`gradient_corrected` (``use_min`` False) fused into one loop
    over the neighbours: the step needs C_i only for this one gradient, and both sums run over the same
    neighbours with the same weight W / r^2. Every term is the same expression in the same order as
    in the two separate operators, so the result is the same to the last bit
    (tests/test_mps_operators.py); it saves one pass over the short lists per step."""
    for i in prange(n_rows):
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        gx = 0.0
        gy = 0.0
        reference = phi[i]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == DUMMY and not include_dummy:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < re * re and r2 > 0.0:
                w = weight(np.sqrt(r2), re, kernel)
                c = w / r2
                mxx += c * dx * dx
                mxy += c * dx * dy
                myy += c * dy * dy
                g = (phi[j] - reference) / r2 * w
                gx += g * dx
                gy += g * dy
        gx *= DIM / n0
        gy *= DIM / n0
        c00, c01, c11 = _corrective_inverse(mxx, mxy, myy, n0, min_eigenvalue)
        out[i, 0] = c00 * gx + c01 * gy
        out[i, 1] = c01 * gx + c11 * gy


@njit(cache=True, parallel=True)
def number_density_rate(pos, vel, start, nbr, n_rows, re, kernel, out):  # Khayyer & Gotoh (2009), HS
    """Dn/Dt_i = sum_j dW/dr (r_ij . u_ij) / |r_ij|, r_ij = r_j - r_i, u_ij = u_j - u_i: the exact
    time derivative of the number density (7) under the velocities u (the higher-order source HS;
    for Eq. (5) this is -sum_j re / |r_ij|^3 r_ij . u_ij, Khayyer & Gotoh's printed form)."""
    for i in prange(n_rows):
        s = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < re * re and r2 > 0.0:
                r = np.sqrt(r2)
                s += weight_derivative(r, re, kernel) * ((vel[j, 0] - vel[i, 0]) * dx + (vel[j, 1] - vel[i, 1]) * dy) / r
        out[i] = s


@njit(cache=True)
def ppe_source_hs_ecs(rate_star, n_k, n_previous, dt_previous, n0, rho, dt, surface, error_compensation,
                      out):  # Khayyer & Gotoh (2009) HS + Khayyer & Gotoh (2011) ECS
    """Right-hand side of A p = b (A = -<lap>) for

        <lap p>_i = -rho / (n0 dt) [Dn/Dt*_i + ECS_i],
        ECS_i = |(n^k_i - n0) / n0| (Dn/Dt)^k_i + |dt (Dn/Dt)^k_i / n0| (n^k_i - n0) / dt,

    with Dn/Dt* the HS rate at the temporary state (:func:`number_density_rate` of u* at r*) and
    (Dn/Dt)^k = (n^k - n^(k-1)) / dt_previous the rate of the last step. Both ECS terms drive
    the number density back to n0; their coefficients are the instantaneous relative errors, so
    they vanish for a fluid that keeps n = n0 (no fixed relaxation factor like gamma of Eq. (11)).
    ``error_compensation`` False gives HS alone; ``dt_previous`` <= 0 (first step) drops ECS."""
    c = rho / (n0 * dt)
    for i in range(out.shape[0]):
        if surface[i]:
            out[i] = 0.0
            continue
        s = rate_star[i]
        if error_compensation and dt_previous > 0.0:
            rate_k = (n_k[i] - n_previous[i]) / dt_previous
            s += abs((n_k[i] - n0) / n0) * rate_k + abs(dt * rate_k / n0) * (n_k[i] - n0) / dt
        out[i] = c * s


@njit(cache=True, parallel=True)
def shifting_displacement(pos, vel, kind, surface, start, nbr, n_fluid, re, kernel, n0, coefficient, l0, dt,
                          speed_floor, max_diffusion, wall_axis, out):  # Lind et al. (2012) / Khayyer, Gotoh & Shimizu (2017) OPS
    """Particle shifting dr_i = -A l0 |u_i| dt P_i <grad C>_i, with the concentration gradient
    <grad C>_i = (D / n0) sum_j 2 r_ij W / |r_ij|^2 over every neighbour (fluid, wall, dummy):
    zero on a full square lattice, pointing to where the neighbours crowd otherwise.

    ``wall_axis`` (per particle, :func:`smooth_wall_axes`; all zeros = every term in full) keeps only
    the wall-normal component of a side-wall (1: x) or bottom/ceiling (2: y) neighbour's term. Why:
    the tangential components of the fixed wall lattice's terms do not cancel for a fluid particle
    that is not above a wall particle, and pull the rows next to a wall back into the lattice's
    valleys. The shift moves positions without their velocities, so that pull holds back the mass
    but not the momentum of the rows sliding along the wall: in the free sloshing of the verification
    (10 mm) the centre of mass moved at 0.916 of the fluid's mean velocity, and the mode-1 period came
    out 3.5 % long (mean of four ensemble members); with the wall-normal part only, 0.994 and -0.2 %
    (docs/mps.md, "mps-enhanced": "Shifting along the walls").

    P_i = I inside the fluid, and I - n_i (x) n_i (the free-surface normal component removed,
    n_i = F_i / |F_i| of Eq. (13)) for a surface particle and for a particle with a surface particle
    within re, so that shifting never moves particles across the free surface (OPS). The factor
    |u_i| dt (Skillen et al. 2013's form of Lind et al.'s diffusion coefficient) sets its strength;
    |u_i| is taken as at least ``speed_floor``, and A |u_i| dt / l0 at most ``max_diffusion``
    (explicit stability). ``coefficient`` = A."""
    for i in prange(n_fluid):
        gx = 0.0
        gy = 0.0
        fx = 0.0
        fy = 0.0
        near_surface = surface[i]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < re * re and r2 > 0.0:
                r = np.sqrt(r2)
                w = weight(r, re, kernel)
                axis = wall_axis[j]  # 0 for fluid particles and wall corners
                if axis != 2:
                    gx += 2.0 * dx * w / r2
                if axis != 1:
                    gy += 2.0 * dy * w / r2
                fx -= dx * w / r
                fy -= dy * w / r
                if j < surface.shape[0] and kind[j] == FLUID and surface[j]:
                    near_surface = True
        gx *= DIM / n0
        gy *= DIM / n0
        if near_surface:
            norm = np.sqrt(fx * fx + fy * fy)
            if norm > 0.0:
                nx = fx / norm
                ny = fy / norm
                along = gx * nx + gy * ny
                gx -= along * nx
                gy -= along * ny
        speed = max(np.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2), speed_floor)
        # the shift is an explicit diffusion step of the positions, dr = -sigma l0^2 <grad C> with
        # sigma = A U dt / l0: stable only below ~2 / (the stiffness of <grad C>, up to ~10 / l0^2 for
        # neighbours displaced against each other), hence the cap
        sigma = min(coefficient * speed * dt / l0, max_diffusion)
        scale = -sigma * l0 * l0
        out[i, 0] = scale * gx
        out[i, 1] = scale * gy


@njit(cache=True)
def surface_normals(pos, surface, start, nbr, n_fluid, re, kernel, out):  # the direction of Eq. (13)'s F
    """Unit outward normal of each fluid surface particle: the direction of sum_j (r_i - r_j) / r w(r)
    over its neighbours (walls and dummies included), which points away from where its neighbours
    are; zero for the other particles and for a particle with no neighbour (a lone droplet)."""
    for i in range(n_fluid):
        out[i, 0] = 0.0
        out[i, 1] = 0.0
        if not surface[i]:
            continue
        fx = 0.0
        fy = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            r = np.sqrt(dx * dx + dy * dy)
            if r <= 0.0 or r >= re:
                continue
            w = weight(r, re, kernel) / r
            fx += dx * w
            fy += dy * w
        norm = np.sqrt(fx * fx + fy * fy)
        if norm > 1e-12:
            out[i, 0] = fx / norm
            out[i, 1] = fy / norm


@njit(cache=True, inline="always")
def _half_spacing_value(force, i, nx, ny, rho, depth):
    """rho d max(0, -f . n) for particle i (``force`` (1, 2): uniform; else row i)."""
    f = i if force.shape[0] > 1 else 0
    pressing = -(force[f, 0] * nx + force[f, 1] * ny)
    return rho * depth * pressing if pressing > 0.0 else 0.0


@njit(cache=True)
def half_spacing_surface_pressure(normals, force, surface, n_fluid, rho, depth, out):
    """p_s = rho d max(0, -f . n) at each fluid surface particle (0 elsewhere): the pressure a depth d
    (half a spacing) below a free surface of outward normal n under the body force f, i.e. the value
    that puts p = 0 on the surface of the particle's cell instead of at its centre (docs/mps.md,
    "Tanks of one's own"). ``force`` is (1, 2) (uniform) or (n_fluid, 2)."""
    out[:] = 0.0
    for i in range(n_fluid):
        if surface[i]:
            out[i] = _half_spacing_value(force, i, normals[i, 0], normals[i, 1], rho, depth)


@njit(cache=True)
def lift_surface_pressure(pos, kind, surface, start, nbr, n_rows, re_laplacian, kernel, coefficient, p_surface, b,
                          laplacian=EQ8):  # Eq. (8) / HL with known Dirichlet values
    """b_i += coefficient sum_j w_ij p_j over the surface neighbours j of each non-surface row i: the
    known pressures of the Dirichlet rows moved to the right-hand side (:func:`ppe_matrix` leaves
    their columns out, which is the same when they are 0)."""
    for i in range(n_rows):
        if surface[i]:
            continue
        acc = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if kind[j] == DUMMY or not surface[j] or p_surface[j] == 0.0:
                continue
            r = np.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
            if r < re_laplacian:
                acc += laplacian_weight(r, re_laplacian, kernel, laplacian) * p_surface[j]
        b[i] += coefficient * acc


@njit(cache=True)
def surface_dirichlet_values(pos, kind, surface, short_start, short_nbr, long_start, long_nbr, n_fluid, n_rows,
                             re_density, re_laplacian, kernel, laplacian, coefficient, surface_diag, rho, depth,
                             force, normals, p_surface, b):
    """The half-spacing surface values into the PPE's right-hand side in one call, from the positions
    (the initial pressure; a step reads them from its sums, :func:`surface_dirichlet_values_from_sums`):
    the normals, the values p_s (:func:`half_spacing_surface_pressure`), b_s = surface_diag p_s on the
    surface rows (their diagonal is surface_diag) and the lift of the known values into their
    neighbours' rows (:func:`lift_surface_pressure`)."""
    surface_normals(pos, surface, short_start, short_nbr, n_fluid, re_density, kernel, normals)
    half_spacing_surface_pressure(normals, force, surface, n_fluid, rho, depth, p_surface)
    for j in range(n_fluid):
        if surface[j]:
            b[j] = surface_diag * p_surface[j]
    lift_surface_pressure(pos, kind, surface, long_start, long_nbr, n_rows, re_laplacian, kernel, coefficient,
                          p_surface, b, laplacian)


@njit(cache=True)
def surface_dirichlet_values_from_sums(surface_vector, kind, surface, start, nbr, n_fluid, n_rows, pair_weights,
                                       coefficient, surface_diag, rho, depth, force, p_surface, b):
    """:func:`surface_dirichlet_values` from what :func:`neighbourhood_sums` kept at the same positions:
    the normal from its sum of Eq. (13) (``surface_vector``, the same sum as :func:`surface_normals`'s)
    and the lift's weights from its pair weights (``pair_weights[k]``, -1 beyond the Laplacian's
    radius), without a pass over the positions."""
    p_surface[:] = 0.0
    for j in range(n_fluid):
        if not surface[j]:
            continue
        norm = np.hypot(surface_vector[j, 0], surface_vector[j, 1])
        value = 0.0
        if norm > 1e-12:
            value = _half_spacing_value(force, j, surface_vector[j, 0] / norm, surface_vector[j, 1] / norm, rho, depth)
        p_surface[j] = value
        b[j] = surface_diag * value
        if value == 0.0:
            continue
        for k in range(start[j], start[j + 1]):
            i = nbr[k]
            if i >= n_rows or kind[i] == DUMMY or surface[i] or pair_weights[k] < 0.0:
                continue
            b[i] += coefficient * pair_weights[k] * value
