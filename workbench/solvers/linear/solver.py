"""Linear potential-flow sloshing in a rectangular tank (solver ``linear``): the small-amplitude reference.

Method (Faltinsen & Timokha, *Sloshing*, 2009, ch. 5; modal theory). Tank frame, still depth h,
length L, modes cos(k_n x), k_n = n pi / L, natural frequencies

    omega_n^2 = g k_n tanh(k_n h).                                               (natural_frequencies)

The free surface is eta = sum_n beta_n(t) cos(k_n x). The absolute flow is a potential; with the
Stokes-Joukowski potential Omega for the roll part, projecting the linear dynamic free-surface
condition on the modes gives, for a pivot at p = (p_x, p_y) with lab acceleration a_x and roll theta,

    beta_n'' + 2 zeta omega_n beta_n' + omega_n^2 beta_n
        = -(omega_n^2 / g) [ c_n (a_x + g theta) + Omega_n theta'' ],               (modal_forcing)

    c_n = (2/L) int_0^L x cos(k_n x) dx = (2/L) ((-1)^n - 1) / k_n^2,
    Omega_n = p_y c_n + (32 / (h L)) sum_{m odd} 1 / (mu_m^2 (mu_m^2 + k_n^2)),   mu_m = m pi / h  (n odd),

so sway excites only the odd modes. Pressure (linear Bernoulli in the tank frame, gauge):

    p / rho = (a_x + g theta)(L/2 - x) + (g + a_y)(h - y) + theta'' (mean Omega(., h) - Omega(x, y))
              + sum_n (g beta_n + c_n (a_x + g theta) + Omega_n theta'') cos(k_n x) cosh(k_n y) / cosh(k_n h)

and p = 0 where the probe is above the linear free surface h + eta (a dry probe). The fluid starts
at rest relative to the tank. ``zeta`` is an optional modal damping ratio (default 0: inviscid).
Valid for small motions and a full-width layer only: that is its use, the reference line the
nonlinear solvers depart from.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from workbench.model.case import Case
from workbench.errors import InputError, SolverFailure
from workbench.model.motion import TankMotion
from workbench.rundir.snapshots import write_surface
from workbench.model.theory import natural_frequencies, wavenumbers
from workbench.solvers.settings import SettingTable, integer, number
from workbench.solvers.base import Solver, SolverResult


def sway_projection(length: float, n_modes: int) -> np.ndarray:
    """c_n: cosine-mode coefficients of x on [0, L] (zero for even n)."""
    k = wavenumbers(length, n_modes)
    n = np.arange(1, n_modes + 1)
    return (2.0 / length) * (((-1.0) ** n) - 1.0) / k**2


def _odd_mu(depth: float, n_terms: int) -> np.ndarray:
    return np.arange(1, 2 * n_terms, 2) * np.pi / depth


def stokes_joukowski_projection(length: float, depth: float, pivot_y: float, n_modes: int,
                                n_terms: int = 400) -> np.ndarray:
    """Omega_n: cosine-mode coefficients of the Stokes-Joukowski potential on the still surface."""
    k = wavenumbers(length, n_modes)
    mu = _odd_mu(depth, n_terms)
    series = (32.0 / (depth * length)) * np.sum(1.0 / (mu[None, :] ** 2 * (mu[None, :] ** 2 + k[:, None] ** 2)), axis=1)
    odd = (np.arange(1, n_modes + 1) % 2) == 1
    return pivot_y * sway_projection(length, n_modes) + np.where(odd, series, 0.0)


def stokes_joukowski_potential(x, y, length: float, depth: float, pivot, n_terms: int = 400) -> np.ndarray:
    """Omega(x, y) on the still-water rectangle: harmonic, dOmega/dn = (z x (r - p)) . n on all sides.

    Omega = X Y - (h - 2 p_y)(x - L/2) + sum_{m odd} b_m cos(mu_m y) sinh(mu_m (x - L/2)),
    b_m = 8 / (h mu_m^3 cosh(mu_m L / 2)), with X, Y relative to the pivot.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    px, py = pivot
    mu = _odd_mu(depth, n_terms)
    u = (x - 0.5 * length)[..., None]
    half = 0.5 * length
    # sinh(mu u) / cosh(mu L/2) without overflow, |u| <= L/2
    ratio = (np.exp(mu * (u - half)) - np.exp(-mu * (u + half))) / (1.0 + np.exp(-mu * length))
    series = np.sum((8.0 / (depth * mu**3)) * np.cos(mu * y[..., None]) * ratio, axis=-1)
    return (x - px) * (y - py) - (depth - 2.0 * py) * (x - half) + series


def steady_sway_wall_elevation(case: Case, omega: float, n_modes: int = 200) -> float:
    """Closed-form steady amplitude of eta at the left wall under sway A sin(omega t) (linear, inviscid).

    beta_n = c_n A omega^2 omega_n^2 / (g (omega_n^2 - omega^2)) sin(omega t); eta(0) = sum beta_n.
    """
    L, h, g = case.tank.length, case.water.depth, case.gravity
    wn = natural_frequencies(L, h, g, n_modes)
    c = sway_projection(L, n_modes)
    return float(np.sum(c * case.motion.amplitude * omega**2 * wn**2 / (g * (wn**2 - omega**2))))


class LinearModel:
    """The modal equations of one case, ready to integrate and to evaluate pressures."""

    def __init__(self, case: Case, n_modes: int, damping_ratio: float = 0.0):
        self.case = case
        self.motion = TankMotion.from_case(case)
        self.L, self.h, self.g = case.tank.length, case.water.depth, case.gravity
        self.rho = case.fluid.density
        self.n = n_modes
        self.k = wavenumbers(self.L, n_modes)
        self.omega = natural_frequencies(self.L, self.h, self.g, n_modes)
        self.zeta = damping_ratio
        self.c = sway_projection(self.L, n_modes)
        self.pivot = self.motion.pivot
        self.omega_n = stokes_joukowski_projection(self.L, self.h, self.pivot[1], n_modes)
        self.mean_surface_omega = (0.5 * self.L - self.pivot[0]) * (self.h - self.pivot[1])

    def forcing_terms(self, t):
        """(a_x + g theta, a_y, theta'') at time(s) t."""
        kin = self.motion.kinematics(t)
        return kin.acceleration[..., 0] + self.g * kin.angle, kin.acceleration[..., 1], kin.angular_acceleration

    def rhs(self, t: float, state: np.ndarray) -> np.ndarray:  # modal_forcing
        beta, dbeta = state[: self.n], state[self.n:]
        ax_eff, _, alpha = self.forcing_terms(t)
        force = -(self.omega**2 / self.g) * (self.c * ax_eff + self.omega_n * alpha)
        return np.concatenate([dbeta, force - 2.0 * self.zeta * self.omega * dbeta - self.omega**2 * beta])

    def elevation(self, beta: np.ndarray, x) -> np.ndarray:
        """eta(x) for mode amplitudes beta (n_t, n_modes) -> (n_t, n_x)."""
        return np.atleast_2d(beta) @ np.cos(np.outer(self.k, np.atleast_1d(x)))

    def pressure(self, t: np.ndarray, beta: np.ndarray, x: float, y: float) -> np.ndarray:
        """Gauge pressure at a wall point (x, y) for the times t and mode amplitudes beta (n_t, n_modes)."""
        ax_eff, ay, alpha = self.forcing_terms(t)
        L, h, g = self.L, self.h, self.g
        shape = np.cos(self.k * x) * np.cosh(self.k * y) / np.cosh(self.k * h)
        modal = (g * beta + np.outer(ax_eff, self.c) + np.outer(alpha, self.omega_n)) @ shape
        sj = self.mean_surface_omega - float(stokes_joukowski_potential(x, y, L, h, self.pivot))
        p = self.rho * (ax_eff * (0.5 * L - x) + (g + ay) * (h - y) + alpha * sj + modal)
        wet = y <= h + self.elevation(beta, x)[:, 0]
        return np.where(wet, p, 0.0)


class LinearSolver(Solver):
    name = "linear"
    description = "linear potential-flow modal solution for a rectangular tank (Faltinsen & Timokha 2009)"
    version = "1"
    plan_order = 10
    report_order = 50
    reference_rank = 50
    colour = "tab:gray"
    line_style = ":"
    settings = SettingTable(
        integer("n_modes", 32, "number of cosine modes kept", minimum=1),
        number("damping_ratio", 0.0, "modal damping ratio zeta (0 = inviscid)", minimum=0.0),
        number("rtol", 1e-9, "relative tolerance of the DOP853 time integration", minimum=0.0, maximum=1.0,
               minimum_open=True, maximum_open=True),
        integer("surface_points", 241, "points along each free-surface snapshot", minimum=2),
    )

    def check_case(self, case: Case) -> None:
        if case.water.depth is None:
            raise InputError(case.path, "water", "the linear solver needs a full-width layer",
                             "water.depth (not [[water.box]])")

    #: 4096 modes run case1's 10 s in 22 s and 0.4 GB (the default is 32); beyond ~1000 the shortest
    #: wavelength, 2 L / n, is below the capillary scale of a model tank anyway
    max_elements = 4096
    element_name = "modes"
    element_setting = "n_modes"

    def element_count(self, case: Case, settings: dict) -> int:
        return int(settings["n_modes"])

    def run(self, case: Case, settings: dict, run_dir, progress) -> SolverResult:
        model = LinearModel(case, settings["n_modes"], settings["damping_ratio"])
        times = run_dir.sampler.times
        end = case.run.end_time
        n = model.n
        state = np.zeros(2 * n)
        # integrate in chunks so that progress can be shown and the samples stream into the run
        chunk = max(0.25, end / 40.0)
        t_start, nfev, i0 = 0.0, 0, 0
        snapshot_states: dict[float, np.ndarray] = {}
        while t_start < end - 1e-12:
            t_stop = min(t_start + chunk, end)
            last = t_stop >= end - 1e-12
            # the last chunk takes every remaining sample (a sample time may round to just above the
            # end time); each sample is evaluated at itself clipped into the chunk, so that it is one
            # of the integrator's output times exactly
            i1 = len(times) if last else int(np.searchsorted(times, t_stop, side="right"))
            evals = np.clip(times[i0:i1], t_start, t_stop)
            snaps = [s for s in case.run.snapshot_times if t_start - 1e-12 <= s <= t_stop + 1e-12 and s not in snapshot_states]
            t_eval = np.unique(np.clip(np.concatenate([evals, snaps, [t_stop]]), t_start, t_stop))
            sol = solve_ivp(model.rhs, (t_start, t_stop), state, method="DOP853", t_eval=t_eval,
                            rtol=settings["rtol"], atol=1e-12, max_step=max(end / 200.0, 1e-3))
            if not sol.success or not np.all(np.isfinite(sol.y)):
                raise SolverFailure(f"modal integration failed: {sol.message}", time=t_start)
            nfev += sol.nfev
            beta = sol.y[:n].T
            idx = np.searchsorted(sol.t, evals)
            if len(evals):
                run_dir.sampler.append_exact(
                    np.column_stack([model.pressure(evals, beta[idx], p.x, p.y) for p in case.probes]))
            for s in snaps:
                j = int(np.argmin(np.abs(sol.t - s)))
                snapshot_states[s] = beta[j]
            state = sol.y[:, -1]
            t_start, i0 = t_stop, i1
            progress.update(t_start, f"modes {n}")

        x = np.linspace(0.0, case.tank.length, settings["surface_points"])
        for s, beta in snapshot_states.items():
            eta = model.elevation(beta, x)[0]
            write_surface(run_dir.snapshot_dir, s, [np.column_stack([x, case.water.depth + eta])])
        return SolverResult(
            steps=nfev,
            counts={"modes": n},
            resolution=None,
            details={"method": "DOP853", "rhs_evaluations": nfev,
                     "natural_periods_s": (2 * np.pi / model.omega[:3]).round(6).tolist()},
        )
