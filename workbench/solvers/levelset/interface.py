"""The localized level set: definition, transport, re-initialization, area and contour (paper §1.5-1.7).

phi is a signed distance, positive in water (Eq. (15)), kept only in a band |phi| <= gamma2 and
clipped to +-gamma2 outside it (Eq. (17)). It is carried by the flow with the cut-off transport
Eq. (18): the cut-off C(phi) of Eq. (19) is 1 near the surface, falls smoothly to 0 between gamma1
and gamma2 and stops the band edge from developing kinks. Space derivatives are HJ-WENO5 taken
from the upwind side, time is integrated with the three-stage TVD Runge-Kutta scheme of Shu & Osher.

Re-initialization solves Eq. (23), d phi / d tau + S_eps(phi0) (|grad phi| - 1) = 0, in pseudo time
with the smoothed sign Eq. (22), S_eps = phi0 / sqrt(phi0^2 + eps^2), eps = one cell; |grad phi| is
the Godunov upwind combination of the WENO5 one-sided derivatives (Eq. (23) read as a convection
along S grad phi / |grad phi|). Optionally (``subcell_fix``) the one-sided differences of cells
next to the surface end on the surface itself, located to second order from phi0 (du Chene, Min &
Gibou 2008, the sub-cell idea of Russo & Smereka 2000): the zero contour then stays where the
transport put it instead of being smeared by the re-initialization, which limits its area drift.

Only cells in the tube (|phi| < gamma2 and their direct neighbours) are updated.

The water area is the area where the piecewise-linear interpolant of phi is positive (each cell
split into four triangles about its centre, corner values averaged from the four cells around
them, continued linearly past the walls): exact for a plane surface, second-order accurate
otherwise, and exactly the measure the optional global area correction uses.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .grid import EVEN, MacGrid, mirror
from .weno import upwind_derivative, weno5_derivatives

# --------------------------------------------------------------------------------------------
# Eqs. (17), (19), (22): definition, cut-off, smoothed sign
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def localize(phi, gamma2):  # Eq. (17)
    """Clip phi to the band: gamma2 above, -gamma2 below (in place)."""
    flat = phi.ravel()
    for k in range(flat.size):
        if flat[k] > gamma2:
            flat[k] = gamma2
        elif flat[k] < -gamma2:
            flat[k] = -gamma2


@njit(cache=True, inline="always")
def cutoff_value(phi, gamma1, gamma2):  # Eq. (19)
    """C(phi): 1 for |phi| < gamma1, the cubic (19b) between gamma1 and gamma2, 0 beyond gamma2."""
    a = abs(phi)
    if a < gamma1:
        return 1.0
    if a > gamma2:
        return 0.0
    return (a - gamma2) ** 2 * (2.0 * a + gamma2 - 3.0 * gamma1) / (gamma2 - gamma1) ** 3


@njit(cache=True)
def cutoff(phi, gamma1, gamma2):  # Eq. (19)
    """C(phi) of an array of phi values."""
    out = np.empty_like(phi)
    a = phi.ravel()
    o = out.ravel()
    for k in range(a.size):
        o[k] = cutoff_value(a[k], gamma1, gamma2)
    return out


@njit(cache=True, inline="always")
def smoothed_sign(phi0, eps):  # Eq. (22)
    """S_eps(phi0) = phi0 / sqrt(phi0^2 + eps^2)."""
    return phi0 / math.sqrt(phi0 * phi0 + eps * eps)


# --------------------------------------------------------------------------------------------
# the tube of cells that are updated
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def tube_cells(phi, gamma2):
    """(n, 2) indices of the cells with |phi| < gamma2 or a 4-neighbour with |phi| < gamma2."""
    nx, ny = phi.shape
    inner = np.abs(phi) < gamma2 * (1.0 - 1e-9)
    mark = np.zeros((nx, ny), dtype=np.bool_)
    count = 0
    for i in range(nx):
        for j in range(ny):
            m = inner[i, j]
            if not m:
                m = ((i > 0 and inner[i - 1, j]) or (i < nx - 1 and inner[i + 1, j])
                     or (j > 0 and inner[i, j - 1]) or (j < ny - 1 and inner[i, j + 1]))
            if m:
                mark[i, j] = True
                count += 1
    cells = np.empty((count, 2), dtype=np.int64)
    k = 0
    for i in range(nx):
        for j in range(ny):
            if mark[i, j]:
                cells[k, 0] = i
                cells[k, 1] = j
                k += 1
    return cells


# --------------------------------------------------------------------------------------------
# transport, Eq. (18), with TVD-RK3
# --------------------------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def transport_rate(phi, uc, vc, cells, dx, dy, gamma1, gamma2, rate):  # Eq. (18)
    """rate = -C(phi) (u phi_x + v phi_y) on the tube, upwind WENO5 derivatives."""
    for k in prange(cells.shape[0]):
        i, j = cells[k, 0], cells[k, 1]
        c = cutoff_value(phi[i, j], gamma1, gamma2)
        if c == 0.0:
            rate[i, j] = 0.0
            continue
        u = uc[i, j]
        v = vc[i, j]
        phix = upwind_derivative(phi, i, j, 0, EVEN, dx, u)
        phiy = upwind_derivative(phi, i, j, 1, EVEN, dy, v)
        rate[i, j] = -c * (u * phix + v * phiy)


@njit(cache=True, parallel=True)
def _rk_combine(out, a, base, b, stage, dt, rate, cells):
    """out = a * base + b * (stage + dt * rate) on the tube cells."""
    for k in prange(cells.shape[0]):
        i, j = cells[k, 0], cells[k, 1]
        out[i, j] = a * base[i, j] + b * (stage[i, j] + dt * rate[i, j])


@njit(cache=True)
def advance_levelset(phi, uc, vc, dt, cells, dx, dy, gamma1, gamma2):  # Eqs. (18), (17)
    """One TVD-RK3 step of the cut-off transport Eq. (18) on the tube, then the clip Eq. (17)."""
    rate = np.zeros_like(phi)
    s1 = phi.copy()
    s2 = phi.copy()
    transport_rate(phi, uc, vc, cells, dx, dy, gamma1, gamma2, rate)
    _rk_combine(s1, 0.0, phi, 1.0, phi, dt, rate, cells)
    transport_rate(s1, uc, vc, cells, dx, dy, gamma1, gamma2, rate)
    _rk_combine(s2, 0.75, phi, 0.25, s1, dt, rate, cells)
    transport_rate(s2, uc, vc, cells, dx, dy, gamma1, gamma2, rate)
    _rk_combine(phi, 1.0 / 3.0, phi, 2.0 / 3.0, s2, dt, rate, cells)
    localize(phi, gamma2)


# --------------------------------------------------------------------------------------------
# re-initialization, Eq. (23)
# --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def godunov_gradient(a, b, c, d, sign):
    """|grad phi| from one-sided derivatives a = D-x, b = D+x, c = D-y, d = D+y, upwind for ``sign``."""
    if sign > 0.0:
        gx = max(max(a, 0.0) ** 2, min(b, 0.0) ** 2)
        gy = max(max(c, 0.0) ** 2, min(d, 0.0) ** 2)
    else:
        gx = max(min(a, 0.0) ** 2, max(b, 0.0) ** 2)
        gy = max(min(c, 0.0) ** 2, max(d, 0.0) ** 2)
    return math.sqrt(gx + gy)


@njit(cache=True, inline="always")
def minmod(a, b):
    if a * b <= 0.0:
        return 0.0
    return a if abs(a) < abs(b) else b


@njit(cache=True)
def interface_distance(pm1, p0, p1, p2, h):
    """Distance from the node of p0 towards the node of p1 (p0 p1 < 0) where phi0 vanishes.

    Quadratic ENO interpolation (second derivative by minmod) as du Chene, Min & Gibou (2008);
    linear where the quadratic term is negligible.
    """
    d2 = minmod(pm1 - 2.0 * p0 + p1, p0 - 2.0 * p1 + p2)
    if abs(d2) > 1e-10 * (abs(p0) + abs(p1)):
        c2 = 0.5 * d2 / (h * h)
        c1 = (p1 - p0) / h
        c0 = 0.5 * (p0 + p1) - 0.125 * d2
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc >= 0.0:
            q = c1 + math.copysign(math.sqrt(disc), c1)
            if q != 0.0:
                x = -2.0 * c0 / q  # the root nearer the midpoint
                if abs(x) <= 0.5 * h:
                    return 0.5 * h + x
    return h * p0 / (p0 - p1)


@njit(cache=True, inline="always")
def _line(q, i, j, axis, k):
    m, _ = mirror((i if axis == 0 else j) + k, q.shape[axis], EVEN)
    return q[m, j] if axis == 0 else q[i, m]


@njit(cache=True, parallel=True)
def subcell_distances(phi0, cells, dx, dy):
    """Per tube cell the distance to the surface of phi0 towards west, east, south, north (-1: none)."""
    out = np.full((cells.shape[0], 4), -1.0)
    for k in prange(cells.shape[0]):
        i, j = cells[k, 0], cells[k, 1]
        for axis in range(2):
            h = dx if axis == 0 else dy
            pm2 = _line(phi0, i, j, axis, -2)
            pm1 = _line(phi0, i, j, axis, -1)
            p0 = phi0[i, j]
            pp1 = _line(phi0, i, j, axis, 1)
            pp2 = _line(phi0, i, j, axis, 2)
            # a mirrored neighbour across a wall is the cell itself: never a crossing
            if p0 * pm1 < 0.0:
                out[k, 2 * axis] = max(interface_distance(pp1, p0, pm1, pm2, h), 1e-6 * h)
            if p0 * pp1 < 0.0:
                out[k, 2 * axis + 1] = max(interface_distance(pm1, p0, pp1, pp2, h), 1e-6 * h)
    return out


@njit(cache=True, inline="always")
def _second_difference(q, i, j, axis, k, h):
    return (_line(q, i, j, axis, k - 1) - 2.0 * _line(q, i, j, axis, k) + _line(q, i, j, axis, k + 1)) / (h * h)


@njit(cache=True, parallel=True)
def reinit_rate(phi, phi0, cells, dist, dx, dy, eps, rate):  # Eq. (23)
    """rate = S_eps(phi0) (1 - |grad phi|) on the tube, Godunov upwinding of HJ-WENO5 derivatives.

    With ``dist`` (sub-cell fix), a one-sided difference that would cross the surface of phi0
    instead ends on it, where phi = 0 (second-order one-sided difference to the sub-cell position).
    """
    for k in prange(cells.shape[0]):
        i, j = cells[k, 0], cells[k, 1]
        s = smoothed_sign(phi0[i, j], eps)
        a, b = weno5_derivatives(phi, i, j, 0, EVEN, dx)
        c, d = weno5_derivatives(phi, i, j, 1, EVEN, dy)
        if dist.shape[0]:
            p = phi[i, j]
            if dist[k, 0] > 0.0:
                sw = dist[k, 0]
                a = p / sw + 0.5 * sw * minmod(_second_difference(phi, i, j, 0, 0, dx), _second_difference(phi, i, j, 0, -1, dx))
            if dist[k, 1] > 0.0:
                se = dist[k, 1]
                b = -p / se - 0.5 * se * minmod(_second_difference(phi, i, j, 0, 0, dx), _second_difference(phi, i, j, 0, 1, dx))
            if dist[k, 2] > 0.0:
                ss = dist[k, 2]
                c = p / ss + 0.5 * ss * minmod(_second_difference(phi, i, j, 1, 0, dy), _second_difference(phi, i, j, 1, -1, dy))
            if dist[k, 3] > 0.0:
                sn = dist[k, 3]
                d = -p / sn - 0.5 * sn * minmod(_second_difference(phi, i, j, 1, 0, dy), _second_difference(phi, i, j, 1, 1, dy))
        rate[i, j] = s * (1.0 - godunov_gradient(a, b, c, d, s))


@njit(cache=True, parallel=True)
def _rk_combine_local(out, a, base, b, stage, dts, rate, cells):
    """out = a * base + b * (stage + dts[k] * rate) with a pseudo-time step per tube cell."""
    for k in prange(cells.shape[0]):
        i, j = cells[k, 0], cells[k, 1]
        out[i, j] = a * base[i, j] + b * (stage[i, j] + dts[k] * rate[i, j])


@njit(cache=True)
def reinitialize(phi, cells, n_steps, dtau, eps, dx, dy, gamma2, subcell_fix):  # Eqs. (22), (23)
    """``n_steps`` TVD-RK3 pseudo-time steps of Eq. (23) on the tube, then the clip Eq. (17).

    With the sub-cell fix a cell whose one-sided difference ends on the surface at distance s takes
    the local pseudo-time step min(dtau, dtau * s / h) (the steady state is the same; it keeps the
    stiff near-surface update stable).
    """
    if n_steps <= 0:
        return
    phi0 = phi.copy()
    rate = np.zeros_like(phi)
    s1 = phi.copy()
    s2 = phi.copy()
    h = min(dx, dy)
    dts = np.full(cells.shape[0], dtau)
    if subcell_fix:
        dist = subcell_distances(phi0, cells, dx, dy)
        for k in range(cells.shape[0]):
            for m in range(4):
                if dist[k, m] > 0.0:
                    dts[k] = min(dts[k], dtau * dist[k, m] / h)
    else:
        dist = np.empty((0, 4))
    for _ in range(n_steps):
        reinit_rate(phi, phi0, cells, dist, dx, dy, eps, rate)
        _rk_combine_local(s1, 0.0, phi, 1.0, phi, dts, rate, cells)
        reinit_rate(s1, phi0, cells, dist, dx, dy, eps, rate)
        _rk_combine_local(s2, 0.75, phi, 0.25, s1, dts, rate, cells)
        reinit_rate(s2, phi0, cells, dist, dx, dy, eps, rate)
        _rk_combine_local(phi, 1.0 / 3.0, phi, 2.0 / 3.0, s2, dts, rate, cells)
    localize(phi, gamma2)


# --------------------------------------------------------------------------------------------
# water area, its global correction, the zero contour
# --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _triangle_fraction(a, b, c):
    """Fraction of a triangle where the linear interpolant of vertex values a, b, c is > 0."""
    if a >= 0.0 and b >= 0.0 and c >= 0.0:
        return 1.0
    if a <= 0.0 and b <= 0.0 and c <= 0.0:
        return 0.0
    # put the vertex whose sign differs from the other two first
    if (a > 0.0) == (b > 0.0):
        a, c = c, a
    elif (a > 0.0) == (c > 0.0):
        a, b = b, a
    f = a * a / ((a - b) * (a - c))
    return f if a > 0.0 else 1.0 - f


@njit(cache=True, parallel=True)
def corner_values(phi):
    """phi at the cell corners (nx+1, ny+1): mean of the four cells around each corner.

    Past the walls the cells are continued by linear extrapolation, so a plane surface gives the
    exact area also where it meets a wall.
    """
    nx, ny = phi.shape
    pad = np.empty((nx + 2, ny + 2))
    pad[1:-1, 1:-1] = phi
    for j in range(1, ny + 1):
        pad[0, j] = 2.0 * phi[0, j - 1] - phi[1, j - 1]
        pad[nx + 1, j] = 2.0 * phi[nx - 1, j - 1] - phi[nx - 2, j - 1]
    for i in range(nx + 2):
        pad[i, 0] = 2.0 * pad[i, 1] - pad[i, 2]
        pad[i, ny + 1] = 2.0 * pad[i, ny] - pad[i, ny - 1]
    out = np.empty((nx + 1, ny + 1))
    for i in prange(nx + 1):
        for j in range(ny + 1):
            out[i, j] = 0.25 * (pad[i, j] + pad[i + 1, j] + pad[i, j + 1] + pad[i + 1, j + 1])
    return out


@njit(cache=True, parallel=True)
def water_area(phi, dx, dy, shift=0.0):
    """Area where the piecewise-linear interpolant of phi + shift is positive (m^2).

    Summed per column in parallel, then over the columns in order: the same bits whatever the
    thread count (a parallel reduction would not be, and after the first impact that difference
    grows into a different flow)."""
    nx, ny = phi.shape
    corners = corner_values(phi)
    quarter = 0.25 * dx * dy
    columns = np.zeros(nx)
    for i in prange(nx):
        total = 0.0
        for j in range(ny):
            pc = phi[i, j] + shift
            c00 = corners[i, j] + shift
            c10 = corners[i + 1, j] + shift
            c11 = corners[i + 1, j + 1] + shift
            c01 = corners[i, j + 1] + shift
            if pc > 0.0 and c00 > 0.0 and c10 > 0.0 and c11 > 0.0 and c01 > 0.0:
                total += 4.0 * quarter
                continue
            if pc <= 0.0 and c00 <= 0.0 and c10 <= 0.0 and c11 <= 0.0 and c01 <= 0.0:
                continue
            total += quarter * (_triangle_fraction(pc, c00, c10) + _triangle_fraction(pc, c10, c11)
                                + _triangle_fraction(pc, c11, c01) + _triangle_fraction(pc, c01, c00))
        columns[i] = total
    area = 0.0
    for k in range(nx):
        area += columns[k]
    return area


@njit(cache=True)
def shift_band(phi, c, gamma2):
    """phi += c inside the band |phi| < gamma2, then the clip Eq. (17); the clipped far field stays put."""
    flat = phi.ravel()
    inner = gamma2 * (1.0 - 1e-9)
    for k in range(flat.size):
        if abs(flat[k]) < inner:
            flat[k] = min(max(flat[k] + c, -gamma2), gamma2)


def area_correction_shift(phi: np.ndarray, target: float, dx: float, dy: float, area: float | None = None) -> float:
    """The constant c for which water_area(phi + c) = target: one Newton step on the same area measure.

    A uniform shift moves the whole surface along its normal by c (dA/dc is the surface length), a
    global correction of the area lost or gained by the transport and re-initialization. The shift
    is bounded by a quarter cell per call.
    """
    h = min(dx, dy)
    a = water_area(phi, dx, dy) if area is None else area
    da = (water_area(phi, dx, dy, 1e-3 * h) - water_area(phi, dx, dy, -1e-3 * h)) / (2e-3 * h)
    if da <= 0.0:
        return 0.0
    return float(np.clip((target - a) / da, -0.25 * h, 0.25 * h))


def zero_contour(phi: np.ndarray, grid: MacGrid) -> list[np.ndarray]:
    """The phi = 0 contour as polylines (tank frame), the cell-centred field continued to the walls."""
    import contourpy

    # wall values from a quadratic with zero normal slope through the first two cell centres
    padded = np.pad(phi, 1, mode="edge")
    padded[0, 1:-1] = (9.0 * phi[0, :] - phi[1, :]) / 8.0
    padded[-1, 1:-1] = (9.0 * phi[-1, :] - phi[-2, :]) / 8.0
    padded[1:-1, 0] = (9.0 * phi[:, 0] - phi[:, 1]) / 8.0
    padded[1:-1, -1] = (9.0 * phi[:, -1] - phi[:, -2]) / 8.0
    x = np.concatenate([[0.0], grid.xc(), [grid.length]])
    y = np.concatenate([[0.0], grid.yc(), [grid.height]])
    gen = contourpy.contour_generator(x, y, padded.T, line_type="Separate")
    return [np.asarray(line, dtype=float) for line in gen.lines(0.0) if len(line) >= 2]
