"""Fifth-order Hamilton-Jacobi WENO one-sided derivatives (Jiang & Peng 2000; Osher & Fedkiw 2003, ch. 3).

From the five one-sided differences v1..v5 around a point the three third-order ENO candidates
are blended with weights that favour the smoothest one, giving fifth order in smooth regions and
non-oscillatory behaviour at kinks (the level set near the band edge, a velocity jump at a jet).
The same routine serves the level-set transport Eq. (18), the re-initialization Eq. (23) and the
momentum advection.
"""

from __future__ import annotations

from numba import njit

from .grid import value_at


@njit(cache=True)
def weno5(v1, v2, v3, v4, v5):
    """HJ-WENO5 combination of five consecutive one-sided differences (Jiang & Peng 2000)."""
    s1 = 13.0 / 12.0 * (v1 - 2.0 * v2 + v3) ** 2 + 0.25 * (v1 - 4.0 * v2 + 3.0 * v3) ** 2
    s2 = 13.0 / 12.0 * (v2 - 2.0 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2
    s3 = 13.0 / 12.0 * (v3 - 2.0 * v4 + v5) ** 2 + 0.25 * (3.0 * v3 - 4.0 * v4 + v5) ** 2
    big = max(v1 * v1, v2 * v2, v3 * v3, v4 * v4, v5 * v5)
    eps = 1e-6 * big + 1e-99
    a1 = 0.1 / (s1 + eps) ** 2
    a2 = 0.6 / (s2 + eps) ** 2
    a3 = 0.3 / (s3 + eps) ** 2
    tot = a1 + a2 + a3
    return (a1 * (v1 / 3.0 - 7.0 / 6.0 * v2 + 11.0 / 6.0 * v3)
            + a2 * (-v2 / 6.0 + 5.0 / 6.0 * v3 + v4 / 3.0)
            + a3 * (v3 / 3.0 + 5.0 / 6.0 * v4 - v5 / 6.0)) / tot


@njit(cache=True, inline="always")
def stencil7(q, i, j, axis, kind):
    """q at offsets -3..3 from (i, j) along ``axis``, mirrored across the walls where needed."""
    c = i if axis == 0 else j
    if 3 <= c < q.shape[axis] - 3:  # interior: no mirror needed
        if axis == 0:
            return q[i - 3, j], q[i - 2, j], q[i - 1, j], q[i, j], q[i + 1, j], q[i + 2, j], q[i + 3, j]
        return q[i, j - 3], q[i, j - 2], q[i, j - 1], q[i, j], q[i, j + 1], q[i, j + 2], q[i, j + 3]
    return (value_at(q, i, j, axis, -3, kind), value_at(q, i, j, axis, -2, kind),
            value_at(q, i, j, axis, -1, kind), q[i, j], value_at(q, i, j, axis, 1, kind),
            value_at(q, i, j, axis, 2, kind), value_at(q, i, j, axis, 3, kind))


@njit(cache=True, inline="always")
def weno5_derivatives(q, i, j, axis, kind, h):
    """(left-biased D-, right-biased D+) WENO5 derivatives of q along ``axis`` at (i, j)."""
    qm3, qm2, qm1, q0, qp1, qp2, qp3 = stencil7(q, i, j, axis, kind)
    d1 = (qm2 - qm3) / h
    d2 = (qm1 - qm2) / h
    d3 = (q0 - qm1) / h
    d4 = (qp1 - q0) / h
    d5 = (qp2 - qp1) / h
    d6 = (qp3 - qp2) / h
    return weno5(d1, d2, d3, d4, d5), weno5(d6, d5, d4, d3, d2)


@njit(cache=True, inline="always")
def upwind_derivative(q, i, j, axis, kind, h, speed):
    """The WENO5 derivative of q along ``axis`` taken from the upwind side of ``speed``."""
    qm3, qm2, qm1, q0, qp1, qp2, qp3 = stencil7(q, i, j, axis, kind)
    if speed > 0.0:
        return weno5((qm2 - qm3) / h, (qm1 - qm2) / h, (q0 - qm1) / h, (qp1 - q0) / h, (qp2 - qp1) / h)
    return weno5((qp3 - qp2) / h, (qp2 - qp1) / h, (qp1 - q0) / h, (q0 - qm1) / h, (qm1 - qm2) / h)
