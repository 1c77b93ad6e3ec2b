"""Initial particles of a case: fluid on a square lattice, one wall layer, dummy layers behind it.

Layout (tank frame, spacing l0):

- wall particles on the tank outline itself (x = 0, x = L, y = 0, y = H: every wall, the ceiling
  included), ``wall_layers`` outlines;
- ``dummy_layers`` further outlines behind them at l0, 2 l0, ... outside: they only fill the
  number density of particles near a wall;
- fluid particles on the lattice (i l0, j l0), i, j >= 1, at least l0 from every wall line, where
  the case's initial water is (``Water.signed_distance >= 0`` up to round-off).

Each outline is spaced uniformly along its sides with the spacing nearest to l0, so a tank whose
sides are multiples of l0 gets the exact lattice (case1 at 6 mm: 199 x 20 = 3 980 fluid and
1 824 wall + dummy particles, as in the paper); other tanks get outlines within a few per cent of
l0. Order in the arrays: fluid first, then wall, then dummy (indices never change during a run).

That is the ``wall_lines`` layout, the paper's. Its particles stand for cells of l0 x l0 centred on
them, so the walls' effective surfaces lie half a spacing inside the tank: the water fills L - l0
of the length (short by l0 h of its volume), and the bottom's effective surface is l0 / 2 above
the floor. The ``midway`` layout (``mps-enhanced``, setting ``particle_layout``) puts every wall and
dummy outline half a spacing further out (the first at -l0 / 2, L + l0 / 2, ...) and the fluid on
the cell centres ((i + 1/2) l0, (j + 1/2) l0) inside the water, so the effective walls are the
tank's own and a layer of depth h is h / l0 rows whose cells fill it exactly (case1 at 6 mm:
200 x 20 = 4 000 fluid particles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.model.case import Case

FLUID, WALL, DUMMY = 0, 1, 2
#: where the particles sit (docs/mps.md, "Tanks of one's own"): the paper's, or the cell centres
LAYOUTS = ("wall_lines", "midway")


@dataclass
class ParticleSet:
    pos: np.ndarray  # (N, 2) tank frame
    kind: np.ndarray  # (N,) int8: FLUID, WALL, DUMMY
    n_fluid: int
    n_wall: int
    n_dummy: int

    @property
    def n(self) -> int:
        return len(self.kind)

    @property
    def n_rows(self) -> int:
        """Particles that take part in the pressure equation: fluid and wall."""
        return self.n_fluid + self.n_wall


def outline(x0: float, y0: float, x1: float, y1: float, l0: float) -> np.ndarray:
    """Points around the rectangle [x0, x1] x [y0, y1], corners once, spacing as near l0 as possible."""
    nx = max(1, int(round((x1 - x0) / l0)))
    ny = max(1, int(round((y1 - y0) / l0)))
    xs = np.linspace(x0, x1, nx + 1)
    ys = np.linspace(y0, y1, ny + 1)[1:-1]
    bottom = np.column_stack([xs, np.full_like(xs, y0)])
    top = np.column_stack([xs, np.full_like(xs, y1)])
    left = np.column_stack([np.full_like(ys, x0), ys])
    right = np.column_stack([np.full_like(ys, x1), ys])
    return np.vstack([bottom, top, left, right])


def _lattice_axis(extent: float, l0: float, layout: str) -> np.ndarray:
    """The fluid sites along one tank side of length ``extent``: l0, 2 l0, ... at least l0 from both
    wall lines (``wall_lines``), or the cell centres l0 / 2, 3 l0 / 2, ... inside it (``midway``)."""
    eps = 1e-6 * l0
    if layout == "midway":
        return l0 * (0.5 + np.arange(int(np.floor((extent + eps) / l0))))
    return l0 * np.arange(1, int(np.floor((extent - l0 + eps) / l0)) + 1)


def wall_offset(layout: str, l0: float) -> float:
    """How far outside the tank outline the first wall outline lies: 0 or l0 / 2."""
    return 0.5 * l0 if layout == "midway" else 0.0


def full_tank_lattice(case: Case, l0: float, layout: str = "wall_lines") -> np.ndarray:
    """The fluid lattice sites of the whole tank (as if it were full): the reference neighbourhood of
    the wall particles (the enhanced scheme's PPE, :func:`workbench.solvers.mps.operators.ppe_matrix`)."""
    x, y = np.meshgrid(_lattice_axis(case.tank.length, l0, layout), _lattice_axis(case.tank.height, l0, layout),
                       indexing="ij")
    return np.column_stack([x.ravel(), y.ravel()])


def fluid_lattice(case: Case, l0: float, layout: str = "wall_lines") -> np.ndarray:
    """The sites of the full tank's lattice where the case's initial water is."""
    sites = full_tank_lattice(case, l0, layout)
    keep = case.water.signed_distance(sites[:, 0], sites[:, 1]) >= -1e-6 * l0
    return sites[keep]


def build_particles(case: Case, l0: float, wall_layers: int = 1, dummy_layers: int = 2,
                    layout: str = "wall_lines") -> ParticleSet:
    length, height = case.tank.length, case.tank.height
    if layout not in LAYOUTS:
        raise ValueError(f"particle layout {layout!r}: one of {', '.join(LAYOUTS)}")
    fluid = fluid_lattice(case, l0, layout)
    first = wall_offset(layout, l0)
    walls, dummies = [], []
    for k in range(wall_layers + dummy_layers):
        d = first + k * l0
        ring = outline(-d, -d, length + d, height + d, l0)
        (walls if k < wall_layers else dummies).append(ring)
    wall = np.vstack(walls) if walls else np.zeros((0, 2))
    dummy = np.vstack(dummies) if dummies else np.zeros((0, 2))
    pos = np.ascontiguousarray(np.vstack([fluid, wall, dummy]))
    kind = np.concatenate([np.full(len(fluid), FLUID), np.full(len(wall), WALL),
                           np.full(len(dummy), DUMMY)]).astype(np.int8)
    return ParticleSet(pos=pos, kind=kind, n_fluid=len(fluid), n_wall=len(wall), n_dummy=len(dummy))
