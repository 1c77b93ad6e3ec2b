"""MPS weight functions, Eqs. (5)-(6), the Laplacian weights (Eq. (8), Khayyer & Gotoh's HL), and the
reference constants of a full square lattice.

``n0`` (Eq. (7)), ``lambda`` (Eq. (9)), ``|F|0`` (Eq. (14)) and the Laplacian's normalisation are
computed once from a perfect square lattice of spacing l0, never from the particles of a case, so
that they mean the same in every tank.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: kernel codes passed into the compiled loops (one place decides, see :func:`weight`)
KOSHIZUKA = 0  # Eq. (5)
NONSINGULAR = 1  # Eq. (6)
KERNELS = {"koshizuka": KOSHIZUKA, "nonsingular": NONSINGULAR}

#: Laplacian model codes (one place decides, see :func:`laplacian_weight`)
EQ8 = 0  # Eq. (8), Koshizuka's diffusion model: weight W
HIGHER_ORDER = 1  # Khayyer & Gotoh (2010) HL: weight d2W/dr2 + (1/r) dW/dr
LAPLACIANS = {"eq8": EQ8, "hl": HIGHER_ORDER}


@njit(cache=True, inline="always")
def kernel_koshizuka(r, re):  # Eq. (5)
    """W = re / r - 1 for 0 < r < re; singular at r = 0 (guarded at 1e-9 re)."""
    if r >= re:
        return 0.0
    return re / max(r, 1e-9 * re) - 1.0


@njit(cache=True, inline="always")
def kernel_nonsingular(r, re):  # Eq. (6)
    """W = re / (0.85 r + 0.15 re) - 1 for 0 <= r < re: finite (5.67) at r = 0."""
    if r >= re:
        return 0.0
    return re / (0.85 * r + 0.15 * re) - 1.0


@njit(cache=True, inline="always")
def weight(r, re, kernel):
    """The scheme's kernel: the only place where the kernel choice is looked at."""
    if kernel == KOSHIZUKA:
        return kernel_koshizuka(r, re)
    return kernel_nonsingular(r, re)


@njit(cache=True, inline="always")
def weight_derivative(r, re, kernel):
    """dW/dr of the scheme's kernel (0 outside re): -re / r^2 for Eq. (5), -0.85 re / (0.85 r + 0.15 re)^2
    for Eq. (6). Used by the time derivative of the number density (the HS source)."""
    if r >= re:
        return 0.0
    if kernel == KOSHIZUKA:
        rr = max(r, 1e-9 * re)
        return -re / (rr * rr)
    q = 0.85 * r + 0.15 * re
    return -0.85 * re / (q * q)


@njit(cache=True, inline="always")
def laplacian_weight_higher_order(r, re, kernel):  # Khayyer & Gotoh (2010) HL: d2W/dr2 + (1/r) dW/dr
    """The weight of the higher-order Laplacian (HL) of Khayyer & Gotoh (2010), Appl. Ocean Res. 32, 124:
    in 2-D <lap p>_i = c sum_j (p_j - p_i) (d2W/dr2 + (1/r) dW/dr)(r_ij), the divergence of the MPS
    gradient model (d2W/dr2 + (1/r) dW/dr is the 2-D Laplacian of the radial function W).

    For Eq. (5), W = re / r - 1: dW/dr = -re / r^2, d2W/dr2 = 2 re / r^3, so the weight is
    2 re / r^3 - re / r^3 = re / r^3 (the paper's printed form). For Eq. (6), W = re / q - 1 with
    q = 0.85 r + 0.15 re: dW/dr = -0.85 re / q^2, d2W/dr2 = 2 (0.85)^2 re / q^3, so the weight is
    re (1.445 / q^3 - 0.85 / (r q^2)) = re (0.7225 r - 0.1275 re) / (r q^3). That is negative for
    r < 0.1765 re (0.37 l0 at re = 2.1 l0; the collision model stops pairs closer than 0.8-0.9 l0
    from approaching), where it is taken as 0 so that the PPE matrix stays an M-matrix (positive
    off-diagonal weights only).

    Unlike W the HL weight does not vanish at re (re / r^3 -> 1 / re^2): its support ends with a
    step. The normalisation c is not the paper's 1 / n0 (see :func:`lattice_constants`)."""
    if r >= re:
        return 0.0
    if kernel == KOSHIZUKA:
        rr = max(r, 1e-9 * re)
        return re / (rr * rr * rr)
    rr = max(r, 1e-9 * re)
    q = 0.85 * rr + 0.15 * re
    return max(re * (0.7225 * rr - 0.1275 * re) / (rr * q * q * q), 0.0)


@njit(cache=True, inline="always")
def laplacian_weight(r, re, kernel, laplacian):
    """The Laplacian's pair weight: W for Eq. (8), the HL weight for Khayyer & Gotoh (2010) (the only
    place where the Laplacian choice is looked at)."""
    if laplacian == HIGHER_ORDER:
        return laplacian_weight_higher_order(r, re, kernel)
    return weight(r, re, kernel)


def laplacian_weights(r, re: float, kernel: int, laplacian: int) -> np.ndarray:
    """Vectorised :func:`laplacian_weight` for numpy arrays (tests, set-up)."""
    if laplacian == EQ8:
        return kernel_weight(r, re, kernel)
    r = np.asarray(r, dtype=float)
    out = np.zeros_like(r)
    inside = r < re
    rr = np.maximum(r[inside], 1e-9 * re)
    if kernel == KOSHIZUKA:
        out[inside] = re / rr**3
    else:
        q = 0.85 * rr + 0.15 * re
        out[inside] = np.maximum(re * (0.7225 * rr - 0.1275 * re) / (rr * q**3), 0.0)
    return out


def kernel_weight(r, re: float, kernel: int) -> np.ndarray:
    """Vectorised weight for numpy arrays (tests, set-up)."""
    r = np.asarray(r, dtype=float)
    out = np.zeros_like(r)
    inside = r < re
    if kernel == KOSHIZUKA:
        out[inside] = re / np.maximum(r[inside], 1e-9 * re) - 1.0
    else:
        out[inside] = re / (0.85 * r[inside] + 0.15 * re) - 1.0
    return out


@dataclass(frozen=True)
class LatticeConstants:
    """Reference values of a full square lattice with spacing ``l0``."""

    l0: float
    re_density: float  # radius of number density, gradient, divergence, surface vector (m)
    re_laplacian: float  # radius of the Laplacian (m)
    n0: float  # Eq. (7) with re_density
    n0_laplacian: float  # Eq. (7) with re_laplacian (the n0 of Eq. (8))
    laplacian_lambda: float  # lambda of Eq. (9) with re_laplacian (m^2)
    surface_vector0: float  # |F|0: |F| (Eq. (13)) of a particle on the straight edge of a half lattice
    dim: int = 2
    laplacian: int = EQ8  # the Laplacian model (EQ8 or HIGHER_ORDER)
    #: sum_j of the Laplacian's weight over the lattice (= n0_laplacian for Eq. (8))
    laplacian_weight_sum: float = 0.0
    #: sum_j r_j^2 (Laplacian weight) over the lattice (= n0_laplacian lambda for Eq. (8))
    laplacian_second_moment: float = 0.0

    @property
    def laplacian_coefficient(self) -> float:
        """c of <lap phi>_i = c sum_j (phi_j - phi_i) w_ij: 2 D / (n0 lambda) of Eq. (8); for HL the same
        lattice normalisation 2 D / sum_j r_j^2 w_HL(r_j), which makes both exact for a quadratic field
        on the lattice (sum_j r_j^2 w c = 2 D is lap |r|^2 = 2 D)."""
        if self.laplacian == EQ8:
            return 2.0 * self.dim / (self.n0_laplacian * self.laplacian_lambda)
        return 2.0 * self.dim / self.laplacian_second_moment


def _lattice_offsets(l0: float, reach: float) -> np.ndarray:
    m = int(np.ceil(reach / l0)) + 1
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    offsets = np.column_stack([i.ravel(), j.ravel()]).astype(float) * l0
    return offsets[np.any(offsets != 0.0, axis=1)]


def lattice_constants(l0: float, re_density_factor: float, re_laplacian_factor: float,
                      kernel: int, laplacian: int = EQ8) -> LatticeConstants:
    """n0, n0 of the Laplacian, lambda, |F|0 and the Laplacian's normalisation for the kernel on a square
    lattice (radii as multiples of l0).

    The HL is normalised by 2 D / sum_j r_j^2 w_HL, not by Khayyer & Gotoh's printed 1 / n0: the printed
    factor is not consistent on a lattice (for x^2 + y^2 it gives 2.83 instead of 4 with Eq. (5) at
    re = 2.1 l0, tests/test_mps_operators.py), because w_HL does not vanish at re and its integral
    picks up a boundary term there."""
    re_density, re_laplacian = re_density_factor * l0, re_laplacian_factor * l0
    offsets = _lattice_offsets(l0, max(re_density, re_laplacian))
    r = np.hypot(offsets[:, 0], offsets[:, 1])
    w_density = kernel_weight(r, re_density, kernel)
    w_laplacian = kernel_weight(r, re_laplacian, kernel)
    n0 = float(w_density.sum())
    n0_laplacian = float(w_laplacian.sum())
    laplacian_lambda = float((w_laplacian * r**2).sum() / w_laplacian.sum())  # Eq. (9)
    # |F|0: the particle at the origin of the half lattice y <= 0 (a wall row with the rows behind it)
    half = offsets[:, 1] <= 0.0
    vector = (2.0 / n0) * np.sum((-offsets[half]) / r[half, None] * w_density[half, None], axis=0)  # Eq. (13)
    w_model = laplacian_weights(r, re_laplacian, kernel, laplacian)
    return LatticeConstants(l0=l0, re_density=re_density, re_laplacian=re_laplacian, n0=n0,
                            n0_laplacian=n0_laplacian, laplacian_lambda=laplacian_lambda,
                            surface_vector0=float(np.hypot(*vector)), laplacian=laplacian,
                            laplacian_weight_sum=float(w_model.sum()),
                            laplacian_second_moment=float((w_model * r**2).sum()))
