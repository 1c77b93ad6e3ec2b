"""Sparse kernels shared by the in-house pressure solvers (MPS PPE and level-set projection)."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def gauss_seidel_sweep(indptr, indices, data, x, b, forward):
    """One Gauss-Seidel sweep on the CSR system A x = b, in place, forward or backward through the rows
    (a row without a stored diagonal is taken as having 1 there)."""
    n = indptr.shape[0] - 1
    for m in range(n):
        i = m if forward else n - 1 - m
        s = b[i]
        d = 1.0
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if j == i:
                d = data[k]
            else:
                s -= data[k] * x[j]
        x[i] = s / d
