"""Solving the pressure Poisson equation A p = b every step.

A (see :func:`workbench.solvers.mps.operators.ppe_matrix`) is an SPD M-matrix of fixed size (fluid +
wall particles, indices fixed for the run) that changes a little each step as particles move and
the surface flags change; its diagonal is the first entry of every row.

The solve is a conjugate-gradient iteration preconditioned by one symmetric multigrid V-cycle,
warm-started from the previous pressure:

* The coarse levels (coarsening, interpolation P, R = P^T, coarse operators R A P) come from a
  classical Ruge-Stueben set-up (pyamg) of one step's matrix and are kept for many steps: a set-up
  costs about as much as 40 CG iterations. The fine level of the V-cycle always smooths with the
  *current* matrix. (The first version smoothed with the set-up's own, aged fine matrix: 13-17
  iterations per solve on case1 at 6 mm against 7.6 with the current one and 6.7 with a fresh
  set-up every step; recomputing the coarse operators R A P of the current matrix as well was
  measured and does not help, so they are kept.)
* The set-up is renewed when the iterations since it exceed those of its first solve by
  ``rebuild_excess`` in total (the cost of a set-up, in iterations: the classical rule for renewing
  a resource whose upkeep grows), when a solve needed more than ``rebuild_iterations`` and twice
  as many as the set-up's first, after ``rebuild_every`` solves, and when a solve fails (then it is
  repeated). The rule counts
  iterations only, so a run is reproducible.
* The V-cycle: one forward Gauss-Seidel sweep before the coarse correction, one backward sweep
  after it, so that the preconditioner is symmetric; exact solve on the coarsest level (dense
  inverse). All loops are compiled: pyamg's own Python-level cycle costs more than the arithmetic
  at this size. The row loops of the sweeps run over whole rows without branching on the column
  (the rows are not sorted: a test j < i mispredicts half the time and doubled the sweep's cost).

Convergence: relative residual ||b - A p|| <= tol ||b|| (default 1e-8), checked on the true
residual at the end. The result does not depend on the number of threads.
"""

from __future__ import annotations

import numpy as np
import pyamg
import scipy.sparse as sp
from numba import njit

from workbench.solvers.sparse import SolveStatistics


# ---- CSR kernels (diagonal first in every row) ----------------------------------------------------


@njit(cache=True)
def csr_multiply(indptr, indices, data, x, out):
    """out = A x, one row after another.

    Serial on purpose: at this size (a few thousand rows, ~12 entries a row, ~0.07 ms) a parallel
    loop over the rows costs more than it saves under the passive OpenMP wait policy the solvers set
    (workbench/solvers/__init__.py): the threads sleep between regions and take longer to wake than
    the product takes. Measured on one step's matrix of case1 at 6 mm, two threads, solves in
    isolation: 0.73-0.75 of the time of the same CG with a ``prange`` product. In a run (the first
    second of case1, whole process, 4 pairs in turn) it made no measurable difference (0.99,
    0.88-1.08): there the threads are still awake from the neighbour passes. It stays as the one
    product of the solver (it was two); the same row sums in the same order, hence the same bits
    (docs/mps.md, "Speed, issue 25, third part")."""
    for i in range(indptr.shape[0] - 1):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        out[i] = s


@njit(cache=True)
def forward_sweep(indptr, indices, data, b, x):
    """One forward Gauss-Seidel sweep on A x = b, in place (the diagonal is each row's first entry)."""
    for i in range(indptr.shape[0] - 1):
        start = indptr[i]
        s = b[i]
        for k in range(start + 1, indptr[i + 1]):
            s -= data[k] * x[indices[k]]
        x[i] = s / data[start]


@njit(cache=True)
def backward_sweep(indptr, indices, data, b, x):
    """One backward Gauss-Seidel sweep on A x = b, in place."""
    for m in range(indptr.shape[0] - 1):
        i = indptr.shape[0] - 2 - m
        start = indptr[i]
        s = b[i]
        for k in range(start + 1, indptr[i + 1]):
            s -= data[k] * x[indices[k]]
        x[i] = s / data[start]


# ---- the hierarchy: coarse levels of a set-up, fine level of the current matrix ---------------


class Hierarchy:
    """The coarse levels of a Ruge-Stueben set-up (pyamg), flattened into arrays for the compiled
    V-cycle (level l's part of a flattened array starts at ``*_row_offsets[l]`` /
    ``*_entry_offsets[l]``). Coarse operator l is the set-up's level l + 1; P and R of level l map
    between levels l and l + 1; level 0 is the matrix of each solve."""

    def __init__(self, matrix: tuple, method: str = "rs", max_coarse: int = 60):
        indptr, indices, data = matrix
        n = len(indptr) - 1
        # copies: the set-up must not touch the solver's matrix, whose rows keep their diagonal first
        # for the sweeps; pyamg's smoothed aggregation sorts the column indices of the matrix it is
        # given in place, and with the arrays shared that moved the diagonals and every V-cycle gave NaN
        csr = sp.csr_matrix((data.copy(), indices.copy(), indptr.copy()), shape=(n, n))
        if method == "sa":
            setup = pyamg.smoothed_aggregation_solver(csr, symmetry="symmetric", max_coarse=max_coarse)
        else:
            setup = pyamg.ruge_stuben_solver(csr, max_coarse=max_coarse)
        levels = setup.levels
        self.operator_complexity = float(setup.operator_complexity())
        self.sizes = np.array([level.A.shape[0] for level in levels], np.int64)
        self.vector_offsets = np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.int64)
        placeholder = [_csr_arrays(sp.identity(1, format="csr"))]  # one level: never read
        self.coarse = _flatten([_csr_arrays(level.A, diagonal_first=True) for level in levels[1:]] or placeholder)
        self.interpolation = _flatten([_csr_arrays(level.P) for level in levels[:-1]] or placeholder)
        self.restriction = _flatten([_csr_arrays(level.R) for level in levels[:-1]] or placeholder)
        self.coarsest_inverse = np.linalg.inv(levels[-1].A.toarray())
        total = int(self.sizes.sum())
        self.work = (np.zeros(total), np.zeros(total), np.zeros(total))

    def arrays(self) -> tuple:
        return (self.sizes, self.vector_offsets, *self.coarse, *self.interpolation, *self.restriction,
                self.coarsest_inverse, *self.work)


def _csr_arrays(matrix, diagonal_first: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indptr int64, indices int32, data float64) of a scipy sparse matrix; with ``diagonal_first``
    each row's diagonal entry is moved to the front (what the sweeps expect)."""
    m = sp.csr_matrix(matrix)
    m.sort_indices()
    indptr, indices, data = m.indptr.astype(np.int64), m.indices.astype(np.int32), m.data.astype(np.float64)
    if diagonal_first:
        _move_diagonal_first(indptr, indices, data)
    return indptr, indices, data


@njit(cache=True)
def _move_diagonal_first(indptr, indices, data):
    for i in range(indptr.shape[0] - 1):
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] == i:
                first = indptr[i]
                indices[k], indices[first] = indices[first], indices[k]
                data[k], data[first] = data[first], data[k]
                break


def _flatten(matrices: list[tuple]) -> tuple:
    """(indptr, indices, data, row offsets, entry offsets) of a list of CSR arrays, concatenated."""
    row_offsets = np.concatenate([[0], np.cumsum([len(m[0]) for m in matrices])[:-1]]).astype(np.int64)
    entry_offsets = np.concatenate([[0], np.cumsum([len(m[1]) for m in matrices])[:-1]]).astype(np.int64)
    return (np.concatenate([m[0] for m in matrices]).astype(np.int64),
            np.concatenate([m[1] for m in matrices]).astype(np.int32),
            np.concatenate([m[2] for m in matrices]).astype(np.float64), row_offsets, entry_offsets)


@njit(cache=True)
def v_cycle(f_indptr, f_indices, f_data, sizes, vector_offsets,
            c_indptr, c_indices, c_data, c_row_offsets, c_entry_offsets,
            p_indptr, p_indices, p_data, p_row_offsets, p_entry_offsets,
            r_indptr, r_indices, r_data, r_row_offsets, r_entry_offsets,
            coarsest_inverse, work_rhs, work_solution, work_residual, b, out):
    """out = V(b): one symmetric V-cycle over the hierarchy; level 0 is the fine matrix f_*, level
    l >= 1 the coarse operator c_* part l - 1; P and R of level l map between l and l + 1."""
    n_levels = sizes.shape[0]
    n = sizes[0]
    work_rhs[:n] = b
    for level in range(n_levels - 1):
        size = sizes[level]
        offset = vector_offsets[level]
        if level == 0:
            ip, ix, d = f_indptr, f_indices, f_data
        else:
            ip = c_indptr[c_row_offsets[level - 1]:c_row_offsets[level - 1] + size + 1]
            ix = c_indices[c_entry_offsets[level - 1]:]
            d = c_data[c_entry_offsets[level - 1]:]
        solution = work_solution[offset:offset + size]
        solution[:] = 0.0
        forward_sweep(ip, ix, d, work_rhs[offset:offset + size], solution)
        residual = work_residual[offset:offset + size]
        csr_multiply(ip, ix, d, solution, residual)
        for i in range(size):
            residual[i] = work_rhs[offset + i] - residual[i]
        coarse_size = sizes[level + 1]
        coarse_offset = vector_offsets[level + 1]
        rip = r_indptr[r_row_offsets[level]:r_row_offsets[level] + coarse_size + 1]
        csr_multiply(rip, r_indices[r_entry_offsets[level]:], r_data[r_entry_offsets[level]:], residual,
                     work_rhs[coarse_offset:coarse_offset + coarse_size])
    last = vector_offsets[n_levels - 1]
    size = sizes[n_levels - 1]
    for i in range(size):
        s = 0.0
        for j in range(size):
            s += coarsest_inverse[i, j] * work_rhs[last + j]
        work_solution[last + i] = s
    for level in range(n_levels - 2, -1, -1):
        size = sizes[level]
        offset = vector_offsets[level]
        coarse_size = sizes[level + 1]
        coarse_offset = vector_offsets[level + 1]
        correction = work_residual[offset:offset + size]
        pip = p_indptr[p_row_offsets[level]:p_row_offsets[level] + size + 1]
        csr_multiply(pip, p_indices[p_entry_offsets[level]:], p_data[p_entry_offsets[level]:],
                     work_solution[coarse_offset:coarse_offset + coarse_size], correction)
        for i in range(size):
            work_solution[offset + i] += correction[i]
        if level == 0:
            ip, ix, d = f_indptr, f_indices, f_data
        else:
            ip = c_indptr[c_row_offsets[level - 1]:c_row_offsets[level - 1] + size + 1]
            ix = c_indices[c_entry_offsets[level - 1]:]
            d = c_data[c_entry_offsets[level - 1]:]
        backward_sweep(ip, ix, d, work_rhs[offset:offset + size], work_solution[offset:offset + size])
    out[:] = work_solution[:n]


@njit(cache=True)
def relative_residual(indptr, indices, data, x, b):
    r = np.empty(b.shape[0])
    csr_multiply(indptr, indices, data, x, r)
    num = 0.0
    den = 0.0
    for i in range(b.shape[0]):
        num += (b[i] - r[i]) ** 2
        den += b[i] * b[i]
    return np.sqrt(num / den) if den > 0.0 else 0.0


@njit(cache=True)
def preconditioned_cg(indptr, indices, data, b, x, tol, maxiter, sizes, vector_offsets,
                      c_indptr, c_indices, c_data, c_row_offsets, c_entry_offsets,
                      p_indptr, p_indices, p_data, p_row_offsets, p_entry_offsets,
                      r_indptr, r_indices, r_data, r_row_offsets, r_entry_offsets,
                      coarsest_inverse, work_rhs, work_solution, work_residual):
    """CG from x (in place) preconditioned by one V-cycle; returns (iterations, converged)."""
    n = b.shape[0]
    r = np.empty(n)
    csr_multiply(indptr, indices, data, x, r)
    for i in range(n):
        r[i] = b[i] - r[i]
    target = tol * np.sqrt(np.dot(b, b))
    if np.sqrt(np.dot(r, r)) <= target:
        return 0, True
    z = np.empty(n)
    v_cycle(indptr, indices, data, sizes, vector_offsets, c_indptr, c_indices, c_data, c_row_offsets,
            c_entry_offsets, p_indptr, p_indices, p_data, p_row_offsets, p_entry_offsets, r_indptr, r_indices,
            r_data, r_row_offsets, r_entry_offsets, coarsest_inverse, work_rhs, work_solution, work_residual, r, z)
    direction = z.copy()
    rz = np.dot(r, z)
    q = np.empty(n)
    for iteration in range(1, maxiter + 1):
        csr_multiply(indptr, indices, data, direction, q)
        curvature = np.dot(direction, q)
        if curvature <= 0.0:
            return iteration, False
        step = rz / curvature
        for i in range(n):
            x[i] += step * direction[i]
            r[i] -= step * q[i]
        if np.sqrt(np.dot(r, r)) <= target:
            return iteration, True
        v_cycle(indptr, indices, data, sizes, vector_offsets, c_indptr, c_indices, c_data, c_row_offsets,
                c_entry_offsets, p_indptr, p_indices, p_data, p_row_offsets, p_entry_offsets, r_indptr, r_indices,
                r_data, r_row_offsets, r_entry_offsets, coarsest_inverse, work_rhs, work_solution, work_residual,
                r, z)
        rz_new = np.dot(r, z)
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            direction[i] = z[i] + beta * direction[i]
    return maxiter, False


class PressureSolver:
    def __init__(self, tol: float = 1e-8, maxiter: int = 300, rebuild_every: int = 1000,
                 rebuild_iterations: int = 20, method: str = "rs", rebuild_excess: int = 40):
        self.tol, self.maxiter = tol, maxiter
        self.rebuild_every, self.rebuild_iterations = rebuild_every, rebuild_iterations
        self.rebuild_excess = rebuild_excess
        self.method = method
        self.hierarchy: Hierarchy | None = None
        self.age = 0
        self.first_iterations = 0  # of the first solve after the last set-up
        self.excess = 0  # iterations above that since the set-up
        self.stats = SolveStatistics(f"CG + {method} V-cycle (compiled; coarse levels of a reused set-up, fine "
                                     "level of the current matrix)", tol)

    def _build(self, matrix: tuple) -> None:
        self.hierarchy = Hierarchy(matrix, self.method)
        self.age = 0
        self.excess = 0
        self.stats.hierarchy_builds += 1

    def _needs_build(self) -> bool:
        # a solve above rebuild_iterations renews the set-up only if it also took twice as many
        # iterations as the set-up's first solve: a matrix that is simply harder gains nothing from it
        too_many = self.stats.last_iterations > max(self.rebuild_iterations, 2 * self.first_iterations)
        return (self.hierarchy is None or self.age >= self.rebuild_every or too_many
                or self.excess > self.rebuild_excess)

    def solve(self, matrix: tuple, b: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, bool]:
        """Solve for A given as CSR arrays (indptr, indices, data; the diagonal first in every row);
        returns (p, converged)."""
        if not np.any(b):
            self.stats.record(0, len(b))
            return np.zeros_like(b), True
        if self._needs_build():
            self._build(matrix)
        x, ok, iterations = self._run(matrix, b, x0)
        if not ok:  # an aged set-up: renew it on this very matrix and try again from zero
            self._build(matrix)
            x, ok, more = self._run(matrix, b, np.zeros_like(b))
            iterations += more
        if self.age == 0:
            self.first_iterations = iterations
        else:
            self.excess += max(iterations - self.first_iterations, 0)
        self.age += 1
        self.stats.record(iterations, len(b))
        return x, ok

    def _run(self, matrix: tuple, b: np.ndarray, x0: np.ndarray):
        indptr, indices, data = matrix
        x = np.array(x0, dtype=float, copy=True)
        iterations, ok = preconditioned_cg(indptr, indices, data, b, x, self.tol, self.maxiter,
                                           *self.hierarchy.arrays())
        if ok:  # the criterion on the true residual, not on CG's recurrence
            ok = bool(np.all(np.isfinite(x)) and relative_residual(indptr, indices, data, x, b) <= 10.0 * self.tol)
        return x, ok, iterations
