"""Snapshots of an MPS run: the particles as VTU, and the free surface as polylines.

Particles: the run's field snapshot ``field_t{t:.4f}.vtu`` (the contract of
:mod:`workbench.rundir.snapshots`: point data ``pressure`` gauge Pa, ``velocity`` tank frame m/s,
``water_fraction`` 1 for a fluid particle, ``boundary`` 1 for a wall or dummy particle), and the
MPS's own ``type`` (0 fluid, 1 wall, 2 dummy) and ``surface`` (1 where the scheme flagged a
free-surface particle). Readable by ParaView and pyvista.

Free surface (:func:`free_surface_polylines`, written with
:func:`workbench.rundir.snapshots.write_surface`): an iso-line of a kernel-smoothed colour function
of the fluid particles.

* The colour function is a Wendland C2 sum over the fluid particles with radius
  ``COLOUR_RADIUS`` = 2.5 l0, normalised so that a full square lattice gives 1, on a grid of
  spacing l0 / 2. The particles are mirrored across the walls' effective surfaces, half a spacing
  inside each wall (the wall particles' own row is where the fluid would continue; on the midway
  layout those surfaces are the walls themselves), so the contour meets the walls instead of
  running along them.
* The iso-level is 1/2: the edge of the volume the particles stand for (each particle stands for
  an l0 x l0 cell), half a spacing above the centres of a flat top row (0.49 l0 at this radius): a
  still layer whose top row is at y = h gives y = h + l0 / 2. The first version took the value at
  the top row's centres (0.87 of a full lattice at radius 2 l0) as the level: any dip of the
  function by an eighth, a few particles spread apart, then made a closed loop, and the report's
  snapshots showed dozens of loops inside the water.
* Closed loops that enclose less than ``MIN_LOOP_AREA`` = 2 l0^2, twice the area one particle
  stands for, are dropped, and so are arcs from wall to wall that cut off less than that (closed
  along the shorter way round the tank walls; they appear in the corners of a tank at rest, where
  the particles leave the corner by a fraction of a spacing). A single particle's own peak (0.07
  of a full lattice) never reaches the level, so a region that small holds no resolved water or
  air. Larger holes (entrapped air), droplets and the free surface itself stay.
"""

from __future__ import annotations

from pathlib import Path

import contourpy
import numpy as np
from numba import njit

from workbench.rundir.snapshots import write_particle_field, write_surface

#: radius of the colour function's kernel, in particle spacings
COLOUR_RADIUS = 2.5
#: iso-level of the free surface, as a fraction of the colour function of a full lattice
SURFACE_LEVEL = 0.5
#: closed loops enclosing less than this many l0^2 are particle-noise holes or specks: dropped
MIN_LOOP_AREA = 2.0


def wendland(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.where(q < 1.0, (1.0 - q) ** 4 * (1.0 + 4.0 * q), 0.0)


@njit(cache=True)
def _scatter(points, x0, y0, spacing, nx, ny, radius, out):
    """Add the Wendland C2 kernel of every point to the grid nodes within ``radius``."""
    reach = int(np.ceil(radius / spacing))
    for k in range(points.shape[0]):
        px, py = points[k, 0], points[k, 1]
        ci = int(round((px - x0) / spacing))
        cj = int(round((py - y0) / spacing))
        for i in range(max(ci - reach, 0), min(ci + reach + 1, nx)):
            for j in range(max(cj - reach, 0), min(cj + reach + 1, ny)):
                dx = x0 + i * spacing - px
                dy = y0 + j * spacing - py
                q = np.sqrt(dx * dx + dy * dy) / radius
                if q < 1.0:
                    out[i, j] += (1.0 - q) ** 4 * (1.0 + 4.0 * q)


def full_lattice_sum(l0: float, radius: float) -> float:
    """The colour sum at a node of a full square lattice (the normalisation)."""
    m = int(np.ceil(radius / l0)) + 1
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    return float(wendland(np.hypot(i, j).ravel() * l0 / radius).sum())


def _mirrored(points: np.ndarray, lines_x: tuple[float, float], lines_y: tuple[float, float],
              radius: float) -> np.ndarray:
    out = [points]
    for axis, (lo, hi) in ((0, lines_x), (1, lines_y)):
        base = np.vstack(out)
        extra = []
        for line in (lo, hi):
            near = np.abs(base[:, axis] - line) < radius
            mirrored = base[near].copy()
            mirrored[:, axis] = 2.0 * line - mirrored[:, axis]
            extra.append(mirrored)
        out.append(np.vstack(extra))
    return np.vstack(out)


def colour_function(fluid_pos: np.ndarray, length: float, height: float, l0: float,
                    inset: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(x nodes, y nodes, colour[x, y] normalised to 1 in a full lattice, iso-level of the surface).
    ``inset``: how far inside the tank outline the walls' effective surfaces lie, where the particles
    are mirrored (l0 / 2 for the paper's layout, the default; 0 for the midway layout)."""
    radius = COLOUR_RADIUS * l0
    spacing = 0.5 * l0
    nx = int(np.ceil(length / spacing - 1e-9)) + 1
    ny = int(np.ceil(height / spacing - 1e-9)) + 1
    x = spacing * np.arange(nx)
    y = spacing * np.arange(ny)
    inset = 0.5 * l0 if inset is None else inset
    points = _mirrored(np.ascontiguousarray(fluid_pos, dtype=float), (inset, length - inset),
                       (inset, height - inset), radius)
    field = np.zeros((nx, ny))
    _scatter(points, 0.0, 0.0, spacing, nx, ny, radius, field)
    return x, y, field / full_lattice_sum(l0, radius), SURFACE_LEVEL


def enclosed_area(line: np.ndarray) -> float:
    """Area enclosed by a closed polyline (shoelace formula)."""
    x, y = line[:, 0], line[:, 1]
    return 0.5 * abs(float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1])))


def is_closed(line: np.ndarray) -> bool:
    return len(line) > 2 and bool(np.allclose(line[0], line[-1]))


def _perimeter_coordinate(point: np.ndarray, length: float, height: float, tol: float) -> float | None:
    """Arc length of a point on the tank outline, counter-clockwise from (0, 0); None if it is not on it."""
    x, y = float(point[0]), float(point[1])
    if abs(y) <= tol:
        return x
    if abs(x - length) <= tol:
        return length + y
    if abs(y - height) <= tol:
        return length + height + (length - x)
    if abs(x) <= tol:
        return 2.0 * length + height + (height - y)
    return None


def _perimeter_point(s: float, length: float, height: float) -> np.ndarray:
    s %= 2.0 * (length + height)
    if s <= length:
        return np.array([s, 0.0])
    if s <= length + height:
        return np.array([length, s - length])
    if s <= 2.0 * length + height:
        return np.array([2.0 * length + height - s, height])
    return np.array([0.0, 2.0 * (length + height) - s])


def region_area(line: np.ndarray, length: float, height: float, tol: float) -> float:
    """Area a piece encloses: a closed loop its own; an open arc from wall to wall, closed along the
    shorter way round the tank outline (corners included); inf for an arc that ends inside the tank."""
    if is_closed(line):
        return enclosed_area(line)
    s_end = _perimeter_coordinate(line[-1], length, height, tol)
    s_start = _perimeter_coordinate(line[0], length, height, tol)
    if s_end is None or s_start is None:
        return float("inf")
    perimeter = 2.0 * (length + height)
    forward = (s_start - s_end) % perimeter
    step = forward if forward <= 0.5 * perimeter else forward - perimeter  # signed, the shorter way
    corners = [c for c in (0.0, length, length + height, 2.0 * length + height)]
    passed = []
    for c in corners:
        for k in (-1, 0, 1):
            cc = c + k * perimeter
            offset = cc - s_end
            if (0.0 < offset < step) or (step < offset < 0.0):
                passed.append(offset)
    path = [line] + [_perimeter_point(s_end + o, length, height)[None, :] for o in sorted(passed, key=abs)]
    polygon = np.vstack(path + [line[:1]])
    return enclosed_area(polygon)


def free_surface_polylines(fluid_pos: np.ndarray, length: float, height: float, l0: float,
                           inset: float | None = None) -> list[np.ndarray]:
    """The free surface of the fluid particles as polylines (tank frame, clipped to the tank): the
    colour function's iso-line, without the closed loops smaller than ``MIN_LOOP_AREA`` l0^2."""
    if len(fluid_pos) == 0:
        return []
    x, y, colour, level = colour_function(fluid_pos, length, height, l0, inset)
    generator = contourpy.contour_generator(x=x, y=y, z=colour.T)
    lines = []
    for line in generator.lines(level):
        line = np.asarray(line, dtype=float)
        if len(line) < 2:
            continue
        line[:, 0] = np.clip(line[:, 0], 0.0, length)
        line[:, 1] = np.clip(line[:, 1], 0.0, height)
        if region_area(line, length, height, 1e-6 * l0) < MIN_LOOP_AREA * l0 * l0:
            continue
        lines.append(line)
    return lines


def write_particles(snapshot_dir: Path, t: float, pos: np.ndarray, vel: np.ndarray, pressure: np.ndarray,
                    kind: np.ndarray, surface: np.ndarray) -> Path:
    fluid = np.asarray(kind) == 0
    return write_particle_field(snapshot_dir, t, pos, pressure, vel, fluid.astype(float), boundary=~fluid,
                                extra={"type": np.asarray(kind, dtype=np.int32),
                                       "surface": np.asarray(surface, dtype=np.int32)})


def write_snapshot(snapshot_dir: Path, t: float, pos, vel, pressure, kind, surface, n_fluid: int,
                   length: float, height: float, l0: float, inset: float | None = None) -> None:
    write_particles(snapshot_dir, t, pos, vel, pressure, kind, surface)
    write_surface(snapshot_dir, t, free_surface_polylines(pos[:n_fluid], length, height, l0, inset))
