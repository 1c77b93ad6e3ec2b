"""The uniform staggered (MAC) grid over the tank, in the tank frame, and its wall reflections.

Cell (i, j) covers [i dx, (i+1) dx] x [j dy, (j+1) dy]; the level set phi and the pressure live at
cell centres (shape (nx, ny)), the x-velocity u on the vertical faces x = i dx (shape (nx+1, ny)),
the y-velocity v on the horizontal faces y = j dy (shape (nx, ny+1)). The walls are the outermost
faces, so the wall-normal velocity sits exactly on them.

Stencils that reach past a wall read a mirror image of the field (:func:`mirror`):

- ``EVEN``: cell-centred values and wall-tangential velocities mirror symmetrically
  (zero normal gradient: free slip, and a level set meeting the wall at 90 degrees);
- ``ODD``: the wall-normal velocity, stored on wall nodes, mirrors antisymmetrically (it is zero on
  the wall: no penetration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

EVEN = 0
ODD = 1


@dataclass(frozen=True)
class MacGrid:
    nx: int
    ny: int
    dx: float
    dy: float

    @classmethod
    def over_tank(cls, length: float, height: float, resolution: float) -> "MacGrid":
        """The grid whose cells are as close to ``resolution`` as the tank's sides allow."""
        nx = max(8, int(round(length / resolution)))
        ny = max(8, int(round(height / resolution)))
        return cls(nx, ny, length / nx, height / ny)

    @property
    def h(self) -> float:
        return min(self.dx, self.dy)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @property
    def length(self) -> float:
        return self.nx * self.dx

    @property
    def height(self) -> float:
        return self.ny * self.dy

    def xc(self) -> np.ndarray:
        return (np.arange(self.nx) + 0.5) * self.dx

    def yc(self) -> np.ndarray:
        return (np.arange(self.ny) + 0.5) * self.dy

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates X, Y of shape (nx, ny)."""
        return np.meshgrid(self.xc(), self.yc(), indexing="ij")

    def u_points(self) -> np.ndarray:
        """Positions of the u faces, shape (nx+1, ny, 2)."""
        X, Y = np.meshgrid(np.arange(self.nx + 1) * self.dx, self.yc(), indexing="ij")
        return np.stack([X, Y], -1)

    def v_points(self) -> np.ndarray:
        """Positions of the v faces, shape (nx, ny+1, 2)."""
        X, Y = np.meshgrid(self.xc(), np.arange(self.ny + 1) * self.dy, indexing="ij")
        return np.stack([X, Y], -1)



# ``mirror`` and ``value_at`` are the wall path of the stencils (a few cells a row use them) and are
# called, not inlined (``inline="always"``) like the helpers around them: numba's IR inlining copied
# them into every stencil of every ``prange`` body, and its parfor passes over those bodies were most
# of a 2-minute cold compile of the package (53 s without; the run time and the bits the same;
# docs/levelset.md, "Compiling the kernels on a fresh clone"). The interior helpers stay inlined:
# called instead, they made a run 1.4-1.6 times slower.
@njit(cache=True)
def mirror(m, n, kind):
    """Index and sign of entry ``m`` of a line of ``n`` values continued across the walls."""
    if kind == EVEN:
        if m < 0:
            return -m - 1, 1.0
        if m >= n:
            return 2 * n - 1 - m, 1.0
        return m, 1.0
    # ODD: nodes 0 and n-1 lie on the walls, where the value is zero
    if m < 0:
        return -m, -1.0
    if m > n - 1:
        return 2 * (n - 1) - m, -1.0
    return m, 1.0


@njit(cache=True)
def value_at(q, i, j, axis, k, kind):
    """q at (i + k, j) (axis 0) or (i, j + k) (axis 1), mirrored across the walls."""
    if axis == 0:
        m, s = mirror(i + k, q.shape[0], kind)
        return s * q[m, j]
    m, s = mirror(j + k, q.shape[1], kind)
    return s * q[i, m]


def centre_velocity(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Face velocities averaged to the cell centres."""
    return 0.5 * (u[1:, :] + u[:-1, :]), 0.5 * (v[:, 1:] + v[:, :-1])
