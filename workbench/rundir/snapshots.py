"""Snapshots in one format for every solver: the free surface, and the field.

**The free surface** at time t is a set of polylines in the tank frame, written as

- ``snapshots/surface_t{t:.4f}.csv`` with columns ``t, polyline, x, y`` (m; ``polyline`` numbers
  the separate pieces, points in order along each), and
- ``snapshots/surface_t{t:.4f}.vtu``, the same polylines as VTK line cells (ParaView, pyvista).

**The field** at time t is ``snapshots/field_t{t:.4f}.vtu`` (VTK XML unstructured grid), in the tank
frame (x along the tank from its inner bottom-left corner, y up, z = 0; m), either

- particles: one ``vertex`` cell per particle, the fields as **point data**, or
- a grid: ``quad`` cells (or ``hexahedron`` cells of a mesh one cell deep: their four lowest-z
  nodes are the cell), the fields as **cell data**;

with these fields (further arrays are allowed and ignored by the report):

| name | unit | what it is |
|---|---|---|
| ``pressure`` | Pa | gauge pressure (0 in air / at the free surface) |
| ``velocity`` | m/s | velocity relative to the tank, 2 or 3 components |
| ``water_fraction`` | - | phase indicator: 1 = water, 0 = air; fractional values allowed (a VOF cell) |
| ``boundary`` | - | optional, particles only: 1 = a wall or dummy particle (drawn as the wall), 0 = fluid |

Every solver writes it with :func:`write_particle_field` or :func:`write_cell_field`; an outside
program may write the same file itself (docs/architecture.md, "The snapshot contract"). The
comparison and the report read only these files (:func:`read_field`) and the surface files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import meshio
import numpy as np
import pandas as pd

from workbench.files import atomic_write_csv

SURFACE_PREFIX = "surface_t"
FIELD_PREFIX = "field_t"
#: the fields every field snapshot carries (``boundary`` is optional)
FIELD_NAMES = ("pressure", "velocity", "water_fraction")


def surface_stem(t: float) -> str:
    return f"{SURFACE_PREFIX}{t:.4f}"


def write_surface(snapshot_dir: Path, t: float, polylines: list[np.ndarray]) -> Path:
    """Write the polylines (each an (n, 2) array, tank frame) as CSV and VTU; returns the CSV path."""
    snapshot_dir = Path(snapshot_dir)
    snapshot_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, line in enumerate(polylines):
        line = np.asarray(line, dtype=float).reshape(-1, 2)
        rows.append(pd.DataFrame({"t": t, "polyline": k, "x": line[:, 0], "y": line[:, 1]}))
    df = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=["t", "polyline", "x", "y"])
    csv = snapshot_dir / f"{surface_stem(t)}.csv"
    atomic_write_csv(csv, df, float_format="%.7g")

    points, cells, offset = [], [], 0
    for line in polylines:
        line = np.asarray(line, dtype=float).reshape(-1, 2)
        if len(line) < 2:
            continue
        points.append(np.column_stack([line, np.zeros(len(line))]))
        idx = np.arange(offset, offset + len(line))
        cells.append(np.column_stack([idx[:-1], idx[1:]]))
        offset += len(line)
    if points:
        mesh = meshio.Mesh(np.vstack(points), [("line", np.vstack(cells))])
        tmp = snapshot_dir / f".{surface_stem(t)}.tmp.vtu"
        meshio.write(tmp, mesh)
        tmp.replace(snapshot_dir / f"{surface_stem(t)}.vtu")
    return csv


def read_surface(csv_path: Path) -> tuple[float, list[np.ndarray]]:
    """(t, polylines) from a surface CSV written by :func:`write_surface`."""
    df = pd.read_csv(csv_path)
    if df.empty:
        return float("nan"), []
    t = float(df["t"].iloc[0])
    return t, [g[["x", "y"]].to_numpy() for _, g in df.groupby("polyline", sort=True)]


def surface_files(snapshot_dir: Path) -> list[Path]:
    return sorted(Path(snapshot_dir).glob(f"{SURFACE_PREFIX}*.csv"))


# ---- the field --------------------------------------------------------------------------------


def field_path(snapshot_dir: Path, t: float) -> Path:
    return Path(snapshot_dir) / f"{FIELD_PREFIX}{t:.4f}.vtu"


def _vectors(values, n: int) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(n, -1)
    return np.column_stack([v[:, :2], np.zeros(n)]) if v.shape[1] < 3 else v[:, :3]


def _write_mesh(path: Path, mesh) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.vtu")
    meshio.write(tmp, mesh)
    tmp.replace(path)
    return path


def write_particle_field(snapshot_dir: Path, t: float, positions, pressure, velocity, water_fraction,
                         boundary=None, extra: dict | None = None) -> Path:
    """Particles at time t (tank frame) as the field snapshot; ``extra``: further point arrays."""
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(pos)
    data = {"pressure": np.asarray(pressure, dtype=float).reshape(n), "velocity": _vectors(velocity, n),
            "water_fraction": np.asarray(water_fraction, dtype=float).reshape(n)}
    if boundary is not None:
        data["boundary"] = np.asarray(boundary, dtype=np.int32).reshape(n)
    data.update(extra or {})
    mesh = meshio.Mesh(np.column_stack([pos, np.zeros(n)]), [("vertex", np.arange(n, dtype=np.int64)[:, None])],
                       point_data=data)
    return _write_mesh(field_path(snapshot_dir, t), mesh)


def write_cell_field(snapshot_dir: Path, t: float, points, cells, pressure, velocity, water_fraction,
                     extra: dict | None = None) -> Path:
    """Grid cells at time t as the field snapshot: ``points`` (m, 2) or (m, 3) nodes in the tank frame,
    ``cells`` (n, 4) quads (corner indices around each cell) or (n, 8) hexahedra of a mesh one cell
    deep; ``extra``: further cell arrays."""
    pts = np.asarray(points, dtype=float)
    pts = np.column_stack([pts[:, :2], np.zeros(len(pts))]) if pts.shape[1] < 3 else pts[:, :3]
    cells = np.asarray(cells, dtype=np.int64)
    cell_type = {4: "quad", 8: "hexahedron"}.get(cells.shape[1])
    if cell_type is None:
        raise ValueError(f"cells must be quads (n, 4) or hexahedra (n, 8), got shape {cells.shape}")
    n = len(cells)
    data = {"pressure": [np.asarray(pressure, dtype=float).reshape(n)], "velocity": [_vectors(velocity, n)],
            "water_fraction": [np.asarray(water_fraction, dtype=float).reshape(n)]}
    data.update({k: [np.asarray(v)] for k, v in (extra or {}).items()})
    return _write_mesh(field_path(snapshot_dir, t), meshio.Mesh(pts, [(cell_type, cells)], cell_data=data))


class FieldProblem(ValueError):
    """A field snapshot that does not keep the contract: the message names the file and what is wrong."""


@dataclass
class Field:
    """A field snapshot as read back (tank frame): particles or cells."""

    kind: str  # "particles" | "cells"
    pressure: np.ndarray
    velocity: np.ndarray  # (n, 2)
    water_fraction: np.ndarray
    points: np.ndarray | None = None  # particles: (n, 2) centres
    polygons: np.ndarray | None = None  # cells: (n, 4, 2) corners in order around each cell
    boundary: np.ndarray | None = None  # particles: bool, a wall or dummy particle
    path: Path | None = None


def _cell_polygons(points: np.ndarray, connectivity: np.ndarray) -> np.ndarray:
    """(n, 4, 2) corners of 2-D cells in order around each cell: a quad's four nodes, or the four
    lowest-z nodes of a hexahedron (a 2-D mesh extruded one cell deep), whatever its node order."""
    conn = np.asarray(connectivity)
    if conn.shape[1] > 4:
        z = points[conn][:, :, 2]
        conn = np.take_along_axis(conn, np.argsort(z, axis=1, kind="stable")[:, :4], axis=1)
    xy = points[conn][:, :, :2]
    centre = xy.mean(axis=1, keepdims=True)
    angle = np.arctan2(xy[:, :, 1] - centre[:, :, 1], xy[:, :, 0] - centre[:, :, 0])
    return np.take_along_axis(xy, np.argsort(angle, axis=1)[:, :, None], axis=1)


def read_field(path: Path) -> Field:
    """A field snapshot (see the module docstring); FieldProblem names what it lacks."""
    path = Path(path)
    try:
        mesh = meshio.read(path)
    except (Exception, SystemExit) as err:  # meshio exits on some broken files
        raise FieldProblem(f"{path.name}: not a readable VTU file ({type(err).__name__}: {str(err)[:80]})") from None
    vertex = any(c.type == "vertex" for c in mesh.cells)
    if vertex:
        data = mesh.point_data
        n = len(mesh.points)
        missing = [k for k in FIELD_NAMES if k not in data]
        if missing:
            raise FieldProblem(f"{path.name}: particles without point data {', '.join(missing)}")
        arrays = {k: np.asarray(data[k], dtype=float) for k in FIELD_NAMES}
        boundary = np.asarray(data["boundary"]).reshape(n) != 0 if "boundary" in data else np.zeros(n, bool)
        return Field("particles", arrays["pressure"].reshape(n), arrays["velocity"].reshape(n, -1)[:, :2],
                     arrays["water_fraction"].reshape(n), points=np.asarray(mesh.points)[:, :2], boundary=boundary,
                     path=path)
    k = next((i for i, c in enumerate(mesh.cells) if c.type in ("quad", "hexahedron")), None)
    if k is None:
        raise FieldProblem(f"{path.name}: neither vertex cells (particles) nor quad/hexahedron cells (a grid)")
    missing = [name for name in FIELD_NAMES if name not in mesh.cell_data]
    if missing:
        raise FieldProblem(f"{path.name}: cells without cell data {', '.join(missing)}")
    n = len(mesh.cells[k].data)
    arrays = {name: np.asarray(mesh.cell_data[name][k], dtype=float) for name in FIELD_NAMES}
    return Field("cells", arrays["pressure"].reshape(n), arrays["velocity"].reshape(n, -1)[:, :2],
                 arrays["water_fraction"].reshape(n), polygons=_cell_polygons(np.asarray(mesh.points),
                                                                               mesh.cells[k].data), path=path)
