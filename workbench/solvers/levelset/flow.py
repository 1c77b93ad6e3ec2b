"""Momentum of the water on the MAC grid: advection, viscosity, body force, velocity extension, time step.

The momentum equation in the tank frame, per unit mass,

    du/dt + (u . grad) u = -grad p / rho + nu lap u + f,

with f the body force of :meth:`workbench.motion.TankMotion.body_force` (gravity, pivot acceleration,
Euler, centrifugal, Coriolis), is advanced by a projection method. This module gives the explicit
parts of the predictor u*:

- advection in non-conservative form, each face velocity carried by the face-averaged velocity,
  HJ-WENO5 upwind derivatives (5th order in smooth flow), three-stage TVD Runge-Kutta in time;
- viscosity: the 5-point Laplacian, explicit (for water at centimetre cells the viscous limit
  is far above the advective one);
- the body force at the middle of the step (Coriolis from the velocity at the start).

Walls are free-slip with no penetration: the wall-normal velocity on the wall faces is zero, the
tangential velocity is mirrored evenly (no wall shear); see :mod:`workbench.levelset.grid`.

Only water is solved. A face is "wet" when one of its two cells holds water (phi > 0); the others
get their velocity by extension: layer after layer, each dry face next to known faces takes the mean
of its known neighbours, so that the transport of phi and the WENO stencils near the surface see a
smooth continuation of the water velocity into the air band.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .grid import EVEN, ODD, value_at
from .weno import upwind_derivative

#: extension layers whose velocity is advected along with the wet faces (a WENO5 stencil's reach)
ADVECTED_LAYERS = 3

# --------------------------------------------------------------------------------------------
# which faces are wet, velocity extension into the air band
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def wet_faces(phi):
    """Boolean masks of the interior u and v faces with water (phi > 0) on at least one side."""
    nx, ny = phi.shape
    wu = np.zeros((nx + 1, ny), dtype=np.bool_)
    wv = np.zeros((nx, ny + 1), dtype=np.bool_)
    for i in range(1, nx):
        for j in range(ny):
            wu[i, j] = phi[i - 1, j] > 0.0 or phi[i, j] > 0.0
    for i in range(nx):
        for j in range(1, ny):
            wv[i, j] = phi[i, j - 1] > 0.0 or phi[i, j] > 0.0
    return wu, wv


@njit(cache=True, inline="always")
def _push_unknown_neighbours(i, j, layer, first_i, last_i, first_j, last_j, cand, nc):
    """Append the not yet reached neighbours of face (i, j) to cand (marked -2 so they enter once)."""
    for d in range(4):
        a = i + (d == 0) - (d == 1)
        b = j + (d == 2) - (d == 3)
        if first_i <= a <= last_i and first_j <= b <= last_j and layer[a, b] == -1:
            layer[a, b] = -2
            cand[nc, 0] = a
            cand[nc, 1] = b
            nc += 1
    return nc


@njit(cache=True)
def extend_velocity(q, known, n_layers, first_i, last_i, first_j, last_j):
    """Extend face values q from the ``known`` faces into the others, ``n_layers`` layers deep (in place).

    Layer k holds the unknown faces next to layers < k; each takes the mean of those neighbours.
    Faces left unknown after the last layer are set to zero. Rows ``first_i..last_i`` and columns
    ``first_j..last_j`` are the non-wall faces; wall faces keep their (zero) value and are no source.
    Returns the layer index of every face (0 = known, -1 = never reached).
    """
    n0, n1 = q.shape
    layer = np.full((n0, n1), -1, dtype=np.int64)
    front = np.empty((n0 * n1, 2), dtype=np.int64)
    cand = np.empty((n0 * n1, 2), dtype=np.int64)
    nf = 0
    for i in range(first_i, last_i + 1):
        for j in range(first_j, last_j + 1):
            if known[i, j]:
                layer[i, j] = 0
                front[nf, 0] = i
                front[nf, 1] = j
                nf += 1
    for k in range(1, n_layers + 1):
        nc = 0
        for f in range(nf):
            nc = _push_unknown_neighbours(front[f, 0], front[f, 1], layer, first_i, last_i, first_j, last_j, cand, nc)
        for c in range(nc):
            i, j = cand[c, 0], cand[c, 1]
            total = 0.0
            count = 0
            for d in range(4):
                a = i + (d == 0) - (d == 1)
                b = j + (d == 2) - (d == 3)
                if first_i <= a <= last_i and first_j <= b <= last_j and 0 <= layer[a, b] < k:
                    total += q[a, b]
                    count += 1
            q[i, j] = total / count
        for c in range(nc):
            layer[cand[c, 0], cand[c, 1]] = k
        front, cand = cand, front
        nf = nc
    for i in range(first_i, last_i + 1):
        for j in range(first_j, last_j + 1):
            if layer[i, j] < 0:
                q[i, j] = 0.0
    return layer


def extend_face_velocities(u, v, phi, n_layers):
    """Extend u and v from the wet faces of phi into the air band; returns the layer maps."""
    nx, ny = phi.shape
    wu, wv = wet_faces(phi)
    u_layer = extend_velocity(u, wu, n_layers, 1, nx - 1, 0, ny - 1)
    v_layer = extend_velocity(v, wv, n_layers, 0, nx - 1, 1, ny - 1)
    return u_layer, v_layer


# --------------------------------------------------------------------------------------------
# advection with WENO5 + TVD-RK3
# --------------------------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def advection_rates(u, v, u_layer, v_layer, dx, dy, ru, rv):
    """ru = -(u du/dx + v du/dy) on the u faces, rv likewise on the v faces.

    Only on the wet faces and the first ADVECTED_LAYERS extension layers (the reach of a WENO5
    stencil); faces further out keep their value through the Runge-Kutta stages.
    """
    nx = v.shape[0]
    ny = u.shape[1]
    for i in prange(1, nx):
        for j in range(ny):
            if u_layer[i, j] < 0 or u_layer[i, j] > ADVECTED_LAYERS:
                ru[i, j] = 0.0
                continue
            uu = u[i, j]
            vv = 0.25 * (v[i - 1, j] + v[i, j] + v[i - 1, j + 1] + v[i, j + 1])
            dudx = upwind_derivative(u, i, j, 0, ODD, dx, uu)
            dudy = upwind_derivative(u, i, j, 1, EVEN, dy, vv)
            ru[i, j] = -(uu * dudx + vv * dudy)
    for i in prange(nx):
        for j in range(1, ny):
            if v_layer[i, j] < 0 or v_layer[i, j] > ADVECTED_LAYERS:
                rv[i, j] = 0.0
                continue
            vv = v[i, j]
            uu = 0.25 * (u[i, j - 1] + u[i + 1, j - 1] + u[i, j] + u[i + 1, j])
            dvdx = upwind_derivative(v, i, j, 0, EVEN, dx, uu)
            dvdy = upwind_derivative(v, i, j, 1, ODD, dy, vv)
            rv[i, j] = -(uu * dvdx + vv * dvdy)


@njit(cache=True, parallel=True)
def _combine(out, a, base, b, stage, dt, rate):
    o = out.ravel()
    x = base.ravel()
    s = stage.ravel()
    r = rate.ravel()
    for k in prange(o.size):
        o[k] = a * x[k] + b * (s[k] + dt * r[k])


@njit(cache=True)
def advect_velocity(u, v, u_layer, v_layer, dx, dy, dt):
    """(u, v) carried by themselves over dt: WENO5 in space, TVD-RK3 in time (new arrays)."""
    ru = np.zeros_like(u)
    rv = np.zeros_like(v)
    u1 = np.empty_like(u)
    v1 = np.empty_like(v)
    u2 = np.empty_like(u)
    v2 = np.empty_like(v)
    un = np.empty_like(u)
    vn = np.empty_like(v)
    advection_rates(u, v, u_layer, v_layer, dx, dy, ru, rv)
    _combine(u1, 0.0, u, 1.0, u, dt, ru)
    _combine(v1, 0.0, v, 1.0, v, dt, rv)
    advection_rates(u1, v1, u_layer, v_layer, dx, dy, ru, rv)
    _combine(u2, 0.75, u, 0.25, u1, dt, ru)
    _combine(v2, 0.75, v, 0.25, v1, dt, rv)
    advection_rates(u2, v2, u_layer, v_layer, dx, dy, ru, rv)
    _combine(un, 1.0 / 3.0, u, 2.0 / 3.0, u2, dt, ru)
    _combine(vn, 1.0 / 3.0, v, 2.0 / 3.0, v2, dt, rv)
    return un, vn


# --------------------------------------------------------------------------------------------
# viscosity and body force: the rest of the predictor
# --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _laplacian(q, i, j, dx, dy, kind_x, kind_y):
    c = q[i, j]
    return ((value_at(q, i, j, 0, -1, kind_x) - 2.0 * c + value_at(q, i, j, 0, 1, kind_x)) / (dx * dx)
            + (value_at(q, i, j, 1, -1, kind_y) - 2.0 * c + value_at(q, i, j, 1, 1, kind_y)) / (dy * dy))


@njit(cache=True)
def add_forces(us, vs, u, v, fu, fv, wu, wv, nu, dx, dy, dt):
    """u* += dt (f + nu lap u^n) on the wet faces; the wall-normal faces stay at zero."""
    nx = v.shape[0]
    ny = u.shape[1]
    for i in range(1, nx):
        for j in range(ny):
            if wu[i, j]:
                us[i, j] += dt * (fu[i, j] + nu * _laplacian(u, i, j, dx, dy, ODD, EVEN))
    for i in range(nx):
        for j in range(1, ny):
            if wv[i, j]:
                vs[i, j] += dt * (fv[i, j] + nu * _laplacian(v, i, j, dx, dy, EVEN, ODD))
    us[0, :] = 0.0
    us[nx, :] = 0.0
    vs[:, 0] = 0.0
    vs[:, ny] = 0.0


class BodyForce:
    """The body force per unit mass on the u and v faces, from the shared motion module."""

    def __init__(self, motion, grid):
        self.motion = motion
        self.grid = grid
        self.rotates = bool(motion.rotates)
        self.pu = grid.u_points()
        self.pv = grid.v_points()
        self.fu = np.zeros((grid.nx + 1, grid.ny))
        self.fv = np.zeros((grid.nx, grid.ny + 1))

    def faces(self, t: float, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(fu, fv): x-force on the u faces and y-force on the v faces at time t."""
        if not self.rotates:
            f = self.motion.uniform_body_force(t)
            self.fu.fill(f[0])
            self.fv.fill(f[1])
            return self.fu, self.fv
        # the Coriolis term needs both velocity components at each face
        v_at_u = np.zeros_like(u)
        v_at_u[1:-1, :] = 0.25 * (v[:-1, :-1] + v[1:, :-1] + v[:-1, 1:] + v[1:, 1:])
        u_at_v = np.zeros_like(v)
        u_at_v[:, 1:-1] = 0.25 * (u[:-1, :-1] + u[1:, :-1] + u[:-1, 1:] + u[1:, 1:])
        self.fu[:] = self.motion.body_force(self.pu, t, np.stack([u, v_at_u], -1))[..., 0]
        self.fv[:] = self.motion.body_force(self.pv, t, np.stack([u_at_v, v], -1))[..., 1]
        return self.fu, self.fv

    def max_magnitude(self, t: float) -> tuple[float, float]:
        """Largest |f_x|, |f_y| over the tank without the Coriolis part (for the time step)."""
        if not self.rotates:
            f = self.motion.uniform_body_force(t)
            return abs(float(f[0])), abs(float(f[1]))
        corners = np.array([[0.0, 0.0], [self.grid.length, 0.0], [0.0, self.grid.height],
                            [self.grid.length, self.grid.height]])
        f = self.motion.body_force(corners, t)
        return float(np.abs(f[:, 0]).max()), float(np.abs(f[:, 1]).max())


# --------------------------------------------------------------------------------------------
# time step
# --------------------------------------------------------------------------------------------


def time_step(u_max: float, v_max: float, f_max: tuple[float, float], nu: float, dx: float, dy: float,
              cfl: float, max_dt: float, rotation_rate: float = 0.0) -> float:
    """Kang, Fedkiw & Liu (2000): dt (C + V + sqrt((C + V)^2 + 4 G)) / 2 <= cfl.

    C = |u|/dx + |v|/dy (advection), V = 2 nu (1/dx^2 + 1/dy^2) (viscosity),
    G = |f_x|/dx + |f_y|/dy (gravity waves: dt ~ sqrt(h / g) at rest). A rotating tank also keeps
    dt * 2 |theta'| <= cfl (Coriolis).
    """
    c = u_max / dx + v_max / dy
    visc = 2.0 * nu * (1.0 / dx**2 + 1.0 / dy**2)
    g = f_max[0] / dx + f_max[1] / dy
    cv = c + visc
    denom = cv + math.sqrt(cv * cv + 4.0 * g)
    dt = max_dt if denom <= 0.0 else min(max_dt, 2.0 * cfl / denom)
    if rotation_rate > 0.0:
        dt = min(dt, cfl / (2.0 * rotation_rate))
    return dt
