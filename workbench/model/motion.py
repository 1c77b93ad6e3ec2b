"""Prescribed tank motion and the tank/lab frame transforms: one module for every solver.

The tank is a rigid body. A point with tank coordinates ``r`` (origin at the inner bottom-left
corner) sits in the lab at

    X(t) = p + d(t) + R(theta(t)) (r - p)

where ``p`` is the pivot in tank coordinates (also its lab position at rest), ``d(t)`` the lab-frame
displacement of the pivot and ``theta(t)`` the roll angle, counter-clockwise positive (x right,
y up). Sway is ``d = (A sin(2 pi t / T), 0)``, ``theta = 0`` (paper Eq. (24)).

A solver working in the tank frame feels, per unit mass, the body force

    f = R(-theta) (g_lab - d'') - theta'' z x s + theta'^2 s - 2 theta' z x v_rel,   s = r - p

(gravity, pivot acceleration, Euler, centrifugal, Coriolis), with ``z x (a, b) = (-b, a)``.

Tables are interpolated by a twice-differentiable cubic spline (an interpolating not-a-knot spline,
or a least-squares B-spline on uniform knots when the case gives ``knot_spacing``); derivatives come
from that same spline, so positions, velocities and accelerations are consistent to round-off.

Shapes: every function takes a time ``t`` (scalar or array) and, where relevant, points or vectors
of shape ``(..., 2)``; the results broadcast ``t`` against the leading dimensions of the points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .case import Case, MotionSpec, Tank
from .table_spline import TableSpline


@dataclass(frozen=True)
class Kinematics:
    """Rigid-body state of the tank at time(s) t (lab frame)."""

    displacement: np.ndarray  # d, shape t.shape + (2,)
    velocity: np.ndarray  # d'
    acceleration: np.ndarray  # d''
    angle: np.ndarray  # theta, rad
    angular_velocity: np.ndarray  # theta'
    angular_acceleration: np.ndarray  # theta''


def _cross_z(v: np.ndarray) -> np.ndarray:
    """z x v for in-plane vectors v (..., 2)."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _rotate(v: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """R(theta) v, counter-clockwise rotation, broadcasting theta over v's leading dims."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


class TankMotion:
    """Kinematics of a case's prescribed motion (see the module docstring for the formulas)."""

    def __init__(self, spec: MotionSpec, tank: Tank, gravity: float):
        self.spec = spec
        self.tank = tank
        self.gravity = float(gravity)
        self.g_lab = np.array([0.0, -self.gravity])
        # translation-only motions rotate about nothing; the pivot is then irrelevant
        self.pivot = np.array(spec.pivot if spec.pivot is not None else (0.0, 0.0), dtype=float)
        self._splines = None
        if spec.table_data is not None:
            t = spec.table_data[:, 0]
            self._splines = [TableSpline(t, spec.table_data[:, k], spec.knot_spacing) for k in (1, 2, 3)]

    @classmethod
    def from_case(cls, case: Case) -> "TankMotion":
        return cls(case.motion, case.tank, case.gravity)

    @classmethod
    def at_rest(cls, case: Case) -> "TankMotion":
        """The case's tank without motion: the frame map of a solver that works in the tank frame
        (tank and lab coordinates coincide)."""
        return cls(MotionSpec(type="none"), case.tank, case.gravity)

    # ---- the three scalar histories and their derivatives ------------------------------------

    def _histories(self, t: np.ndarray, nu: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, theta) of the pivot or their nu-th time derivatives."""
        spec = self.spec
        zero = np.zeros_like(t)
        if spec.type == "none":
            return zero, zero, zero
        if spec.type in ("sway", "roll") and spec.table_data is None:
            omega = 2.0 * np.pi / spec.period
            amp = spec.amplitude if spec.type == "sway" else np.radians(spec.amplitude)
            # d^nu/dt^nu of amp sin(omega t) = amp omega^nu sin(omega t + nu pi / 2)
            h = amp * omega**nu * np.sin(omega * t + nu * np.pi / 2)
            return (h, zero, zero) if spec.type == "sway" else (zero, zero, h)
        sx, sy, sth = self._splines
        return sx(t, nu), sy(t, nu), sth(t, nu)

    def kinematics(self, t) -> Kinematics:
        t = np.asarray(t, dtype=float)
        x0, y0, a0 = self._histories(t, 0)
        x1, y1, a1 = self._histories(t, 1)
        x2, y2, a2 = self._histories(t, 2)
        return Kinematics(np.stack([x0, y0], -1), np.stack([x1, y1], -1), np.stack([x2, y2], -1), a0, a1, a2)

    def displacement(self, t) -> np.ndarray:
        x, y, _ = self._histories(np.asarray(t, dtype=float), 0)
        return np.stack([x, y], -1)

    def velocity(self, t) -> np.ndarray:
        x, y, _ = self._histories(np.asarray(t, dtype=float), 1)
        return np.stack([x, y], -1)

    def acceleration(self, t) -> np.ndarray:
        x, y, _ = self._histories(np.asarray(t, dtype=float), 2)
        return np.stack([x, y], -1)

    def angle(self, t) -> np.ndarray:
        return self._histories(np.asarray(t, dtype=float), 0)[2]

    def angular_velocity(self, t) -> np.ndarray:
        return self._histories(np.asarray(t, dtype=float), 1)[2]

    def angular_acceleration(self, t) -> np.ndarray:
        return self._histories(np.asarray(t, dtype=float), 2)[2]

    @property
    def rotates(self) -> bool:
        return self.spec.type == "roll" or (
            self.spec.type == "table" and bool(np.any(self.spec.table_data[:, 3] != 0.0)))

    # ---- frame transforms ---------------------------------------------------------------------

    def tank_to_lab(self, points, t) -> np.ndarray:
        """Lab position X = p + d + R(theta)(r - p) of tank points r."""
        r = np.asarray(points, dtype=float)
        t = np.asarray(t, dtype=float)
        d = self.displacement(t)
        theta = self.angle(t)
        if t.ndim and r.ndim > 1:
            d, theta = d[..., None, :], theta[..., None]
        return self.pivot + d + _rotate(r - self.pivot, theta)

    def lab_to_tank(self, points, t) -> np.ndarray:
        """Inverse of :meth:`tank_to_lab`."""
        X = np.asarray(points, dtype=float)
        t = np.asarray(t, dtype=float)
        d = self.displacement(t)
        theta = self.angle(t)
        if t.ndim and X.ndim > 1:
            d, theta = d[..., None, :], theta[..., None]
        return self.pivot + _rotate(X - self.pivot - d, -theta)

    def vector_to_lab(self, v, t) -> np.ndarray:
        """Tank-frame components of a free vector -> lab-frame components."""
        return _rotate(np.asarray(v, dtype=float), self._theta_like(v, t))

    def vector_to_tank(self, v, t) -> np.ndarray:
        return _rotate(np.asarray(v, dtype=float), -self._theta_like(v, t))

    def _theta_like(self, v, t):
        t = np.asarray(t, dtype=float)
        theta = self.angle(t)
        if t.ndim and np.ndim(v) > 1:
            theta = theta[..., None]
        return theta

    def tank_point_velocity(self, points, t) -> np.ndarray:
        """Lab-frame velocity of material points fixed in the tank: d' + theta' z x R(theta)(r - p)."""
        r = np.asarray(points, dtype=float)
        t = np.asarray(t, dtype=float)
        k = self.kinematics(t)
        d1, theta, w = k.velocity, k.angle, k.angular_velocity
        if t.ndim and r.ndim > 1:
            d1, theta, w = d1[..., None, :], theta[..., None], w[..., None]
        return d1 + w[..., None] * _cross_z(_rotate(r - self.pivot, theta))

    def velocity_to_lab(self, points, v_rel, t) -> np.ndarray:
        """Absolute lab velocity of a fluid point at tank position r moving at v_rel in the tank frame."""
        return self.tank_point_velocity(points, t) + self.vector_to_lab(v_rel, t)

    def velocity_to_tank(self, points, v_lab, t) -> np.ndarray:
        """Relative (tank-frame) velocity of a fluid point of absolute lab velocity v_lab at tank position r."""
        v_lab = np.asarray(v_lab, dtype=float)
        return self.vector_to_tank(v_lab - self.tank_point_velocity(points, t), t)

    # ---- what a tank-frame solver feels -------------------------------------------------------

    def body_force(self, points, t, velocity=None) -> np.ndarray:
        """Body force per unit mass in tank-frame components at tank points (see module docstring).

        ``velocity`` is the tank-frame (relative) velocity for the Coriolis term; None omits it.
        """
        r = np.asarray(points, dtype=float)
        t = np.asarray(t, dtype=float)
        k = self.kinematics(t)
        d2, theta, w, w1 = k.acceleration, k.angle, k.angular_velocity, k.angular_acceleration
        if t.ndim and r.ndim > 1:
            d2, theta, w, w1 = d2[..., None, :], theta[..., None], w[..., None], w1[..., None]
        s = r - self.pivot
        f = _rotate(self.g_lab - d2, -theta)
        f = f - w1[..., None] * _cross_z(s) + (w**2)[..., None] * s
        if velocity is not None:
            f = f - 2.0 * w[..., None] * _cross_z(np.asarray(velocity, dtype=float))
        return f

    def uniform_body_force(self, t) -> np.ndarray:
        """Body force at the pivot with no rotation terms: R(-theta)(g - d''), shape t.shape + (2,).

        For sway this is the whole body force (it is uniform over the tank).
        """
        t = np.asarray(t, dtype=float)
        # only the two histories it needs (the in-house solvers call this twice a step: all nine of
        # kinematics() were ~3 % of an MPS step); the same formulas, hence the same bits
        return _rotate(self.g_lab - self.acceleration(t), -self.angle(t))

    def describe(self) -> str:
        s = self.spec
        if s.type == "none":
            return "tank at rest"
        if s.type == "sway":
            return f"sway x = {s.amplitude:g} sin(2 pi t / {s.period:g}) m"
        if s.type == "roll" and s.table_data is None:
            return f"roll theta = {s.amplitude:g} sin(2 pi t / {s.period:g}) deg about ({s.pivot[0]:g}, {s.pivot[1]:g})"
        kind = "roll table" if s.type == "roll" else "motion table"
        spline = (f"least-squares cubic B-spline, knots every {s.knot_spacing:g} s" if s.knot_spacing
                  else "interpolating cubic spline (not-a-knot)")
        return (f"{kind} {s.table.name}: {len(s.table_data)} rows, t = {s.table_data[0, 0]:g}..{s.end_of_table:g} s, "
                f"pivot ({self.pivot[0]:g}, {self.pivot[1]:g}), {spline}")
