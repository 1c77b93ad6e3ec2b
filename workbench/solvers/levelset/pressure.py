"""Pressure projection with the free-surface condition p = 0 on phi = 0 by the ghost fluid method.

The kinematic pressure P = p / rho at the water cell centres solves

    lap P = div u* / dt,        u^{n+1} = u* - dt grad P,

with dP/dn = 0 on the walls (u* is already zero on them) and P = 0 on the surface. Where a water
cell c has an air neighbour a, the surface crosses the line between their centres at the fraction

    theta = phi_c / (phi_c - phi_a)                                         (Gibou et al. 2002)

of the spacing, and the pressure is continued linearly through P = 0 there: the ghost value is
P_a = P_c (theta - 1) / theta, so the matrix entry of that side becomes 1 / (theta h^2) on the
diagonal and nothing off it. The matrix stays symmetric positive definite. theta is bounded below
by ``theta_min`` so that a surface grazing a cell centre does not make the matrix singular.

Only the water cells are unknowns. The multigrid hierarchy (pyamg smoothed aggregation) is built
on the whole grid, air cells carrying a trivial row, so that its aggregates and prolongator P stay
meaningful while the water moves: at every step the current water rows of P give the two-grid
preconditioner of conjugate gradients

    z = GS_back( z0 + P_w A_c^{-1} P_w^T (r - A z0) ),   z0 = GS_forward(r),

(forward / backward Gauss-Seidel on the current matrix in red-black order, so that each colour is
updated in parallel, the coarse matrix A_c of the last rebuild
factorized once by sparse LU), which is symmetric positive definite. As the water moves the
preconditioner slowly loses quality; the hierarchy is rebuilt from the current matrix when the
iterations CG needed beyond its count right after the last rebuild add up to ``rebuild_after``
(about the cost of a rebuild), or at once when CG fails.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyamg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit, prange

from workbench.solvers.sparse import SolveStatistics, colour_gauss_seidel_sweep


@njit(cache=True, inline="always")
def ghost_fraction(phi_water, phi_air, theta_min):
    """theta: where the surface lies between a water centre (0) and an air centre (1)."""
    theta = phi_water / (phi_water - phi_air)
    return max(theta, theta_min)


@njit(cache=True)
def water_numbering(phi):
    """Row of every water cell (phi > 0) in the Poisson system, -1 for air; and the cells in row order."""
    nx, ny = phi.shape
    index = np.full((nx, ny), -1, dtype=np.int64)
    cells = np.empty(nx * ny, dtype=np.int64)
    n = 0
    for i in range(nx):
        for j in range(ny):
            if phi[i, j] > 0.0:
                index[i, j] = n
                cells[n] = i * ny + j
                n += 1
    return index, cells[:n].copy()


@njit(cache=True)
def assemble_poisson(phi, index, n, us, vs, dx, dy, dt, theta_min):
    """CSR arrays (indptr, indices, data) and rhs of -lap P = -div u* / dt over the n water cells.

    Rows follow ``index``; each row is the 5-point stencil with the ghost-fluid diagonal term
    1 / (theta h^2) for every air neighbour and nothing for a wall (zero flux).
    """
    nx, ny = phi.shape
    ax = 1.0 / (dx * dx)
    ay = 1.0 / (dy * dy)
    indptr = np.zeros(n + 1, dtype=np.int32)
    indices = np.empty(5 * n, dtype=np.int32)
    data = np.empty(5 * n)
    rhs = np.zeros(n)
    nnz = 0
    for i in range(nx):
        for j in range(ny):
            row = index[i, j]
            if row < 0:
                continue
            pc = phi[i, j]
            # neighbours in column order: west, south, (centre), north, east
            diag = 0.0
            centre = -1
            for side in range(5):
                if side == 2:
                    centre = nnz
                    nnz += 1
                    continue
                if side == 0:
                    if i == 0:
                        continue
                    a, col, coef = phi[i - 1, j], index[i - 1, j], ax
                elif side == 1:
                    if j == 0:
                        continue
                    a, col, coef = phi[i, j - 1], index[i, j - 1], ay
                elif side == 3:
                    if j == ny - 1:
                        continue
                    a, col, coef = phi[i, j + 1], index[i, j + 1], ay
                else:
                    if i == nx - 1:
                        continue
                    a, col, coef = phi[i + 1, j], index[i + 1, j], ax
                if a > 0.0:
                    diag += coef
                    indices[nnz] = col
                    data[nnz] = -coef
                    nnz += 1
                else:
                    diag += coef / ghost_fraction(pc, a, theta_min)
            indices[centre] = row
            data[centre] = diag
            indptr[row + 1] = nnz
            div = (us[i + 1, j] - us[i, j]) / dx + (vs[i, j + 1] - vs[i, j]) / dy
            rhs[row] = -div / dt
    return indptr, indices[:nnz].copy(), data[:nnz].copy(), rhs


@njit(cache=True)
def embed_in_grid(indptr, indices, data, cells, n_grid, air_diagonal):
    """The water system as a whole-grid system (row = cell), air cells carrying air_diagonal * P = 0."""
    n = cells.size
    out_ptr = np.zeros(n_grid + 1, dtype=np.int32)
    out_idx = np.empty(indices.size + n_grid - n, dtype=np.int32)
    out_dat = np.empty(indices.size + n_grid - n)
    row_of_cell = np.full(n_grid, -1, dtype=np.int64)
    for r in range(n):
        row_of_cell[cells[r]] = r
    nnz = 0
    for c in range(n_grid):
        r = row_of_cell[c]
        if r < 0:
            out_idx[nnz] = c
            out_dat[nnz] = air_diagonal
            nnz += 1
        else:
            for k in range(indptr[r], indptr[r + 1]):
                out_idx[nnz] = cells[indices[k]]
                out_dat[nnz] = data[k]
                nnz += 1
        out_ptr[c + 1] = nnz
    return out_ptr, out_idx, out_dat


@njit(cache=True)
def correct_velocity(u, v, us, vs, kinematic_pressure, phi, dx, dy, dt, theta_min):
    """u = u* - dt grad P (P = ``kinematic_pressure``, p / rho) on every face with water on a side (ghost pressure on the air side)."""
    nx, ny = phi.shape
    for i in range(1, nx):
        for j in range(ny):
            pl, pr = phi[i - 1, j], phi[i, j]
            if pl > 0.0 and pr > 0.0:
                g = (kinematic_pressure[i, j] - kinematic_pressure[i - 1, j]) / dx
            elif pl > 0.0:
                g = -kinematic_pressure[i - 1, j] / (ghost_fraction(pl, pr, theta_min) * dx)
            elif pr > 0.0:
                g = kinematic_pressure[i, j] / (ghost_fraction(pr, pl, theta_min) * dx)
            else:
                continue
            u[i, j] = us[i, j] - dt * g
    for i in range(nx):
        for j in range(1, ny):
            pb, pt = phi[i, j - 1], phi[i, j]
            if pb > 0.0 and pt > 0.0:
                g = (kinematic_pressure[i, j] - kinematic_pressure[i, j - 1]) / dy
            elif pb > 0.0:
                g = -kinematic_pressure[i, j - 1] / (ghost_fraction(pb, pt, theta_min) * dy)
            elif pt > 0.0:
                g = kinematic_pressure[i, j] / (ghost_fraction(pt, pb, theta_min) * dy)
            else:
                continue
            v[i, j] = vs[i, j] - dt * g
    u[0, :] = 0.0
    u[nx, :] = 0.0
    v[:, 0] = 0.0
    v[:, ny] = 0.0


@njit(cache=True)
def divergence(u, v, phi, dx, dy):
    """Largest |div u| over the water cells (1/s)."""
    nx, ny = phi.shape
    worst = 0.0
    for i in range(nx):
        for j in range(ny):
            if phi[i, j] > 0.0:
                d = abs((u[i + 1, j] - u[i, j]) / dx + (v[i, j + 1] - v[i, j]) / dy)
                worst = max(worst, d)
    return worst


# --------------------------------------------------------------------------------------------
# the two-grid cycle and CG updates, compiled
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def csr_rows(indptr, indices, data, rows):
    """The CSR matrix made of the given rows."""
    n = rows.size
    out_ptr = np.zeros(n + 1, dtype=np.int64)
    for r in range(n):
        out_ptr[r + 1] = out_ptr[r] + indptr[rows[r] + 1] - indptr[rows[r]]
    out_idx = np.empty(out_ptr[n], dtype=np.int64)
    out_dat = np.empty(out_ptr[n])
    for r in range(n):
        k0 = out_ptr[r]
        for k in range(indptr[rows[r]], indptr[rows[r] + 1]):
            out_idx[k0] = indices[k]
            out_dat[k0] = data[k]
            k0 += 1
    return out_ptr, out_idx, out_dat


@njit(cache=True)
def red_black_rows(cells, ny):
    """The water rows split by the colour (i + j) % 2 of their cell: rows of one colour do not couple."""
    red = np.empty(cells.size, dtype=np.int64)
    black = np.empty(cells.size, dtype=np.int64)
    nr = 0
    nb = 0
    for r in range(cells.size):
        c = cells[r]
        if (c // ny + c % ny) % 2 == 0:
            red[nr] = r
            nr += 1
        else:
            black[nb] = r
            nb += 1
    return red[:nr].copy(), black[:nb].copy()


@njit(cache=True, parallel=True)
def residual(ap, aj, ax, x, b):
    """r = b - A x."""
    r = np.empty(b.size)
    for i in prange(b.size):
        acc = b[i]
        for k in range(ap[i], ap[i + 1]):
            acc -= ax[k] * x[aj[k]]
        r[i] = acc
    return r


@njit(cache=True)
def two_grid_down(ap, aj, ax, pp, pj, px, n_coarse, r, colours):
    """Forward Gauss-Seidel (red-black) from zero, then the restricted residual P^T (r - A z): (z, r_coarse)."""
    n = r.size
    z = np.zeros(n)
    colour_gauss_seidel_sweep(ap, aj, ax, z, r, colours, True)
    res = residual(ap, aj, ax, z, r)
    rc = np.zeros(n_coarse)
    for i in range(n):  # P^T res: a scatter, serial
        for k in range(pp[i], pp[i + 1]):
            rc[pj[k]] += px[k] * res[i]
    return z, rc


@njit(cache=True, parallel=True)
def _prolongate_add(pp, pj, px, z, ec):
    for i in prange(z.size):
        acc = 0.0
        for k in range(pp[i], pp[i + 1]):
            acc += px[k] * ec[pj[k]]
        z[i] += acc


@njit(cache=True)
def two_grid_up(ap, aj, ax, pp, pj, px, z, ec, r, colours):
    """z += P e_coarse, then a backward Gauss-Seidel sweep (black-red, in place)."""
    _prolongate_add(pp, pj, px, z, ec)
    colour_gauss_seidel_sweep(ap, aj, ax, z, r, colours, False)


@njit(cache=True, parallel=True)
def csr_matvec(ap, aj, ax, x):
    y = np.empty(ap.size - 1)
    for i in prange(y.size):
        acc = 0.0
        for k in range(ap[i], ap[i + 1]):
            acc += ax[k] * x[aj[k]]
        y[i] = acc
    return y


@njit(cache=True)
def cg_step(x, r, p, Ap, alpha):
    """x += alpha p, r -= alpha A p; returns |r|."""
    s = 0.0
    for i in range(x.size):
        x[i] += alpha * p[i]
        r[i] -= alpha * Ap[i]
        s += r[i] * r[i]
    return np.sqrt(s)


@njit(cache=True)
def cg_direction(p, z, beta):
    for i in range(p.size):
        p[i] = z[i] + beta * p[i]


class CoarseFactor(NamedTuple):
    """Sparse LU of the coarse matrix, Pr A Pc = L U (SuperLU's convention), as arrays for compiled
    triangular solves (L unit lower, U upper, both CSC)."""
    l_ptr: np.ndarray
    l_idx: np.ndarray
    l_val: np.ndarray
    u_ptr: np.ndarray
    u_idx: np.ndarray
    u_val: np.ndarray
    perm_r: np.ndarray
    perm_c: np.ndarray

    @classmethod
    def of(cls, matrix_csc) -> "CoarseFactor":
        factors = spla.splu(matrix_csc)
        L, U = factors.L.tocsc(), factors.U.tocsc()
        L.sort_indices()
        U.sort_indices()
        i64 = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        return cls(i64(L.indptr), i64(L.indices), np.ascontiguousarray(L.data, dtype=float),
                   i64(U.indptr), i64(U.indices), np.ascontiguousarray(U.data, dtype=float),
                   i64(factors.perm_r), i64(factors.perm_c))


@njit(cache=True)
def coarse_solve(l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c, b):
    """x = A^-1 b from Pr A Pc = L U: y = Pr b, L U w = y by column-oriented substitution, x = Pc w."""
    n = b.size
    w = np.empty(n)
    for i in range(n):
        w[perm_r[i]] = b[i]
    for j in range(n):  # L w' = w (forward)
        wj = w[j]
        for k in range(l_ptr[j], l_ptr[j + 1]):
            i = l_idx[k]
            if i == j:
                wj /= l_val[k]
                w[j] = wj
            elif i > j:
                w[i] -= l_val[k] * wj
    for j in range(n - 1, -1, -1):  # U w'' = w' (backward)
        d = 1.0
        for k in range(u_ptr[j], u_ptr[j + 1]):
            if u_idx[k] == j:
                d = u_val[k]
        wj = w[j] / d
        w[j] = wj
        for k in range(u_ptr[j], u_ptr[j + 1]):
            i = u_idx[k]
            if i < j:
                w[i] -= u_val[k] * wj
    x = np.empty(n)
    for i in range(n):
        x[i] = w[perm_c[i]]
    return x


@njit(cache=True)
def two_grid_cycle(ap, aj, ax, pp, pj, px, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c, r, colours):
    """z = M^-1 r, the two-grid preconditioner: Gauss-Seidel down, coarse correction, Gauss-Seidel up."""
    z, rc = two_grid_down(ap, aj, ax, pp, pj, px, perm_r.size, r, colours)
    two_grid_up(ap, aj, ax, pp, pj, px, z, coarse_solve(l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c, rc),
                r, colours)
    return z


@njit(cache=True)
def two_grid_pcg(ap, aj, ax, b, x, pp, pj, px, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c,
                 colours, target, max_iterations):
    """Conjugate gradients on A x = b from x (in place), preconditioned by the two-grid cycle
    (red-black Gauss-Seidel, coarse correction through P and the coarse LU, Gauss-Seidel back).
    Returns (iterations, converged): converged when |r| < target."""
    r = residual(ap, aj, ax, x, b)
    if np.sqrt(np.dot(r, r)) < target:
        return 0, True
    z = two_grid_cycle(ap, aj, ax, pp, pj, px, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c, r, colours)
    p = z.copy()
    rz = np.dot(r, z)
    for it in range(1, max_iterations + 1):
        Ap = csr_matvec(ap, aj, ax, p)
        pAp = np.dot(p, Ap)
        if not pAp > 0.0:
            return it, False
        if cg_step(x, r, p, Ap, rz / pAp) < target:
            return it, True
        z = two_grid_cycle(ap, aj, ax, pp, pj, px, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c, r,
                           colours)
        rz_new = np.dot(r, z)
        cg_direction(p, z, rz_new / rz)
        rz = rz_new
    return max_iterations, False


# --------------------------------------------------------------------------------------------
# the solver
# --------------------------------------------------------------------------------------------


class PressureSolver:
    """Two-grid-preconditioned CG for the ghost-fluid Poisson system, on a reused pyamg hierarchy."""

    def __init__(self, nx: int, ny: int, dx: float, dy: float, rtol: float, rebuild_after: int,
                 max_iterations: int = 300):
        self.nx, self.ny, self.dx, self.dy = nx, ny, dx, dy
        self.rtol = rtol
        self.rebuild_after = rebuild_after
        self.max_iterations = max_iterations
        self.prolongator = None  # whole-grid P of the last rebuild (CSR)
        self.coarse = None  # sparse LU of its coarse matrix (CoarseFactor)
        self.coarse_size = 0
        self.baseline = 0
        self.excess = 0
        self.stats = SolveStatistics("CG + two-grid (pyamg smoothed aggregation, red-black Gauss-Seidel), "
                                     "hierarchy reused", rtol)

    def _rebuild(self, indptr, indices, data, cells) -> None:
        """A new hierarchy from the current water system, embedded in the whole grid."""
        n_grid = self.nx * self.ny
        g = embed_in_grid(indptr, indices, data, cells, n_grid, 2.0 / self.dx**2 + 2.0 / self.dy**2)
        A = sp.csr_matrix((g[2], g[1], g[0]), shape=(n_grid, n_grid))
        # 'local' (Gershgorin) weighting of the Jacobi prolongation smoother: no spectral-radius
        # estimate, which made a rebuild cost ~0.6 s (55x the rest of it) on 240 x 120
        ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_levels=2, max_coarse=10,
                                               smooth=("jacobi", {"weighting": "local"}))
        prolongator = ml.levels[0].P.tocsr()
        prolongator.sort_indices()
        self.prolongator = (prolongator.indptr.astype(np.int64), prolongator.indices.astype(np.int64),
                            prolongator.data.astype(float))
        Ac = ml.levels[1].A.tocsc()
        self.coarse_size = Ac.shape[0]
        self.coarse = CoarseFactor.of(Ac)
        self.stats.hierarchy_builds += 1
        self.excess = 0

    def _pcg(self, A, b, x, prolongator_rows, colours):
        """Preconditioned CG from x; returns (x, iterations, converged)."""
        target = self.rtol * (float(np.linalg.norm(b)) or 1.0)
        its, ok = two_grid_pcg(*A, b, x, *prolongator_rows, *self.coarse, colours, target, self.max_iterations)
        return x, its, ok

    def solve(self, phi, us, vs, dt, theta_min, previous) -> tuple[np.ndarray, int]:
        """Kinematic pressure on the grid (0 in air) and the CG iterations, warm-started from the
        ``previous`` kinematic pressure; RuntimeError if CG fails."""
        index, cells = water_numbering(phi)
        n = cells.size
        indptr, indices, data, rhs = assemble_poisson(phi, index, n, us, vs, self.dx, self.dy, dt, theta_min)
        A = (indptr.astype(np.int64), indices.astype(np.int64), data)
        fresh = self.prolongator is None
        if fresh:
            self._rebuild(indptr, indices, data, cells)
        x0 = previous.ravel()[cells]
        colours = red_black_rows(cells, self.ny)
        for _ in range(2):
            x, its, ok = self._pcg(A, rhs, x0.copy(), csr_rows(*self.prolongator, cells), colours)
            if ok or fresh:
                break
            self._rebuild(indptr, indices, data, cells)
            fresh = True
        if not ok:
            raise RuntimeError(f"pressure CG did not converge in {its} iterations")
        if fresh:
            self.baseline = its
        else:
            self.excess += max(its - self.baseline, 0)
            if self.excess > self.rebuild_after:
                self.prolongator = None  # rebuilt at the next solve, from that step's matrix
        self.stats.record(its, n)
        on_grid = np.zeros(self.nx * self.ny)
        on_grid[cells] = x
        return on_grid.reshape(self.nx, self.ny), its
