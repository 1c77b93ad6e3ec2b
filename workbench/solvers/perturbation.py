"""The small, physically negligible perturbations that make the members of a simulation ensemble.

A violent sloshing impact is chaotic: two runs whose inputs differ in the last bits part ways after a
few impacts (docs/openfoam.md measures case1's later peak means moving by 19-45 % under a change of
the pressure tolerance alone). An ensemble measures that run-to-run part of a solver's numerical
uncertainty: member k (k >= 1) is the ordinary run with one perturbation drawn from its seed, far
below anything a measurement could see; member 0 is the ordinary, unperturbed run itself.

- particles (:func:`displaced_positions`): every fluid particle moved by a uniform random vector of
  at most ``POSITION_FRACTION`` of the particle spacing in x and in y;
- a grid's initial free surface (:func:`surface_displacement`): raised or lowered by a smooth random
  function of x made of the first ``SURFACE_MODES`` cosine modes of the tank length with random
  amplitudes and phases, scaled to at most ``SURFACE_FRACTION`` of the water's height.

The same seed gives the same perturbation on every machine (numpy's PCG64 generator).
"""

from __future__ import annotations

import numpy as np

#: particle displacement bound, in units of the spacing (under the 1 % the issue allows: the lattice
#: keeps every fluid particle at least one spacing from a wall, so it never crosses one)
POSITION_FRACTION = 0.005
#: free-surface displacement bound, in units of the water's height (under 1e-3)
SURFACE_FRACTION = 5e-4
SURFACE_MODES = 8


def generator(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


def displaced_positions(positions: np.ndarray, spacing: float, seed: int,
                        fraction: float = POSITION_FRACTION) -> np.ndarray:
    """``positions`` (n, 2), each moved by a uniform random vector in [-a, a]^2, a = fraction * spacing."""
    a = fraction * spacing
    return positions + generator(seed).uniform(-a, a, size=positions.shape)


def surface_displacement(x: np.ndarray, length: float, amplitude: float, seed: int,
                         modes: int = SURFACE_MODES) -> np.ndarray:
    """A smooth random displacement delta(x) on [0, length] with max |delta| = ``amplitude``:
    sum_m c_m cos(m pi x / L + phi_m), m = 1..modes, c_m ~ U(-1, 1) / m (a red spectrum: no sharp
    wiggle), phi_m ~ U(0, 2 pi), scaled on a fine sampling of the length."""
    rng = generator(seed)
    m = np.arange(1, modes + 1)
    c = rng.uniform(-1.0, 1.0, size=modes) / m
    phase = rng.uniform(0.0, 2.0 * np.pi, size=modes)

    def field(xs: np.ndarray) -> np.ndarray:
        xs = np.asarray(xs, dtype=float)
        return np.tensordot(np.cos(np.multiply.outer(xs, m * np.pi / length) + phase), c, axes=([-1], [0]))

    values = field(x)
    peak = max(float(np.max(np.abs(field(np.linspace(0.0, length, 64 * modes + 1))))),
               float(np.max(np.abs(values))) if np.size(values) else 0.0)
    return amplitude * values / peak if peak > 0 else np.zeros_like(np.asarray(x, dtype=float))


def water_height(case) -> float:
    """The height of the initial water (the layer's depth, or the boxes' vertical extent)."""
    boxes = case.water.boxes
    return float(max(b.y[1] for b in boxes) - min(b.y[0] for b in boxes))
