"""The interFoam mesh of a case: one block of square-ish cells over the tank (tank frame at rest), the
two wall faces that bracket each probe, and the cells under the roof that carry the pressure reference."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import InputError
from workbench.model.case import Case
from workbench.solvers.base import saturating_count


@dataclass(frozen=True)
class FoamMesh:
    """The one-block tank mesh in the tank frame (blockMesh numbers cells x fastest, then y)."""

    length: float
    height: float
    nx: int
    ny: int

    @staticmethod
    def cells_for(case: Case, resolution: float) -> tuple[int, int]:
        """(nx, ny) of the mesh at ``resolution`` (counts capped, not overflowing, for absurd values)."""
        L, H = case.tank.length, case.tank.height
        return max(1, saturating_count(L / resolution)), max(1, saturating_count(H / resolution))

    @classmethod
    def for_case(cls, case: Case, resolution: float) -> "FoamMesh":
        """The mesh at ``resolution``; the cell-count limit is OpenFOAMSolver.max_elements, checked by
        Solver.resolve_settings like every solver's."""
        if not (isinstance(resolution, (int, float)) and resolution > 0 and math.isfinite(resolution)):
            raise InputError(None, "--set resolution", f"must be a positive cell size in m, got {resolution!r}")
        L, H = case.tank.length, case.tank.height
        nx, ny = cls.cells_for(case, resolution)
        if nx < 4 or ny < 4:
            raise InputError(None, "--set resolution", f"{resolution:g} m gives only {nx} x {ny} cells for the "
                             f"{L:g} m x {H:g} m tank", f"a cell size <= {min(L, H) / 4:g} m")
        return cls(L, H, int(nx), int(ny))

    @property
    def dx(self) -> float:
        return self.length / self.nx

    @property
    def dy(self) -> float:
        return self.height / self.ny

    @property
    def dz(self) -> float:
        """One cell thick: the thickness is the cell size (it cancels out of a 2-D result)."""
        return math.sqrt(self.dx * self.dy)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    def x_faces(self) -> np.ndarray:
        return np.linspace(0.0, self.length, self.nx + 1)

    def y_faces(self) -> np.ndarray:
        return np.linspace(0.0, self.height, self.ny + 1)

    def cell_centres(self) -> np.ndarray:
        """(n_cells, 2) tank-frame cell centres in blockMesh order (x fastest)."""
        xc = (np.arange(self.nx) + 0.5) * self.dx
        yc = (np.arange(self.ny) + 0.5) * self.dy
        X, Y = np.meshgrid(xc, yc)  # (ny, nx): row j, column i -> cell i + nx j
        return np.column_stack([X.ravel(), Y.ravel()])

    def box_fractions(self, boxes, top_shift: np.ndarray | None = None) -> np.ndarray:
        """Exact area fraction of each cell covered by the (non-overlapping) boxes, blockMesh order;
        ``top_shift`` (one value per cell column, m) raises each box's top in that column (an
        ensemble member's displaced free surface)."""
        xf, yf = self.x_faces(), self.y_faces()
        frac = np.zeros((self.ny, self.nx))
        shift = np.zeros(self.nx) if top_shift is None else np.asarray(top_shift, dtype=float)
        for b in boxes:
            ox = np.clip(np.minimum(xf[1:], b.x[1]) - np.maximum(xf[:-1], b.x[0]), 0.0, None) / self.dx
            top = b.y[1] + shift  # per column
            oy = np.clip(np.minimum(yf[1:, None], top[None, :]) - np.maximum(yf[:-1, None], b.y[0]), 0.0,
                         None) / self.dy
            frac += oy * ox[None, :]
        return np.clip(frac, 0.0, 1.0).ravel()

    def cell_index(self, points: np.ndarray) -> np.ndarray:
        """blockMesh cell number of tank-frame points (clamped into the tank)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        i = np.clip(np.floor(p[:, 0] / self.dx).astype(int), 0, self.nx - 1)
        j = np.clip(np.floor(p[:, 1] / self.dy).astype(int), 0, self.ny - 1)
        return i + self.nx * j


@dataclass(frozen=True)
class WallProbe:
    """A case probe read as the linear interpolation of two neighbouring wall-face values."""

    name: str
    wall: str
    faces: tuple[tuple[float, float], tuple[float, float]]  # tank-frame face centres
    weight: float  # value = (1 - weight) * face0 + weight * face1
    group: str  # function object name
    columns: tuple[int, int]  # columns of the two faces in that function object's output


def _bracket(s: float, n: int, h: float) -> tuple[int, int, float]:
    """The two face centres (h (k + 1/2), k = k0, k0 + 1) around coordinate s along a wall of n faces."""
    u = s / h - 0.5
    k0 = int(np.clip(math.floor(u), 0, n - 2))
    w = float(np.clip(u - k0, 0.0, 1.0))
    return k0, k0 + 1, w


def wall_probes(case: Case, mesh: FoamMesh) -> list[WallProbe]:
    out: list[WallProbe] = []
    counts: dict[str, int] = {}
    for p in case.probes:
        if p.wall in ("left", "right"):
            k0, k1, w = _bracket(p.y, mesh.ny, mesh.dy)
            x = 0.0 if p.wall == "left" else mesh.length
            faces = ((x, (k0 + 0.5) * mesh.dy), (x, (k1 + 0.5) * mesh.dy))
        else:
            k0, k1, w = _bracket(p.x, mesh.nx, mesh.dx)
            y = 0.0 if p.wall == "bottom" else mesh.height
            faces = (((k0 + 0.5) * mesh.dx, y), ((k1 + 0.5) * mesh.dx, y))
        c = counts.get(p.wall, 0)
        counts[p.wall] = c + 2
        out.append(WallProbe(p.name, p.wall, faces, w, f"wallPressure_{p.wall}", (c, c + 1)))
    return out


def ullage_points(mesh: FoamMesh) -> np.ndarray:
    """Cell centres under the roof where the air pressure is sampled; the first is pRefPoint.

    Mid-tank first (the last place a wave running up the walls reaches), then the quarter points
    and the cells next to the corners. Cell centres never lie on a processor boundary.
    """
    cols = dict.fromkeys([mesh.nx // 2, mesh.nx // 4, (3 * mesh.nx) // 4, 1, mesh.nx - 2])
    y = mesh.height - 0.5 * mesh.dy
    return np.array([[(i + 0.5) * mesh.dx, y] for i in cols])
