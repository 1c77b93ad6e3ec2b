"""Reading an interFoam run back into the workbench's formats.

- Wall pressure: the patchProbes files ``postProcessing/wallPressure_<wall>/0/p`` hold, every time
  step, ``p`` on the two wall faces that bracket each case probe; the probe value is their linear
  interpolation along the wall, made gauge by subtracting the air (ullage) pressure sampled in a
  dry cell under the roof (see :func:`air_reference`, :func:`gauge_pressure`).
- Free surface: at each snapshot time the cells (pyvista's OpenFOAM reader, moved mesh of that
  time) are taken back to the tank frame with ``TankMotion.lab_to_tank``; alpha.water on the
  tank-frame cell-centre grid, padded to the walls with the wall value (zeroGradient), is
  contoured at 0.5 (contourpy, the contour engine of matplotlib) into ordered polylines.
- Mesh motion: the points a run wrote at a time are compared with ``tank_to_lab`` of the
  undisplaced points (the solver records the largest deviation; tests hold it to 1e-6 m).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.model.case import Case
from workbench.errors import SolverFailure
from workbench.model.motion import TankMotion
from workbench.rundir.snapshots import write_cell_field
from .foamfile import read_foam_list
from .mesh import FoamMesh
from .render import AIR_DENSITY, RenderedCase

FOAM_FILE = "case.foam"


# --------------------------------------------------------------------------------------------
# probe files
# --------------------------------------------------------------------------------------------


def read_probe_file(fo_dir: Path, field: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, values[n_t, n_columns]) of a probes/patchProbes function object, all its start times joined."""
    fo_dir = Path(fo_dir)
    starts = sorted((d for d in fo_dir.iterdir() if d.is_dir() and (d / field).is_file()),
                    key=lambda d: float(d.name)) if fo_dir.is_dir() else []
    if not starts:
        raise SolverFailure(f"interFoam wrote no probe output {fo_dir}/<time>/{field}")
    ts, vs = [], []
    for d in starts:
        rows = [ln.split() for ln in (d / field).read_text(encoding="utf-8", errors="replace").splitlines()
                if ln.strip() and not ln.lstrip().startswith("#")]
        if not rows:
            continue
        width = min(len(r) for r in rows)
        arr = np.array([r[:width] for r in rows], dtype=float)
        if ts:  # a restart overlaps the previous file: keep the newer rows
            keep = arr[:, 0] > ts[-1][-1] + 1e-12
            arr = arr[keep]
        ts.append(arr[:, 0])
        vs.append(arr[:, 1:])
    if not ts or sum(len(t) for t in ts) == 0:
        raise SolverFailure(f"interFoam's probe output {fo_dir} is empty")
    return np.concatenate(ts), np.vstack(vs)


#: a reference cell counts as dry (in the air) below this alpha.water
DRY_ALPHA = 1e-3


def gauge_pressure(p: np.ndarray, t: np.ndarray, probe_xy: np.ndarray, p_air: np.ndarray, air_xy: np.ndarray,
                   motion: TankMotion) -> np.ndarray:
    """Gauge wall pressure: p minus the air pressure the probe would feel if it were dry.

    ``p_air`` (n_t,) is p in a dry cell under the roof at ``air_xy`` (n_t, 2; tank frame). The air
    between that cell and the probe adds its own (tiny) hydrostatic column rho_air f . (r - r_air),
    f the body force of the tank frame at time t (gravity and the pivot's acceleration). Removing
    both gives 0 for a dry probe and (rho_w - rho_air) g d under d of water: the in-house solvers'
    meaning (0 = air) to rho_air / rho_w = 0.1 %.
    """
    f = motion.uniform_body_force(t)  # (n_t, 2), tank-frame components
    lever = np.asarray(probe_xy, dtype=float)[None, :, :] - np.asarray(air_xy, dtype=float)[:, None, :]
    air_column = AIR_DENSITY * np.einsum("tk,tpk->tp", f, lever)  # (n_t, n_probes)
    return p - np.asarray(p_air, dtype=float)[:, None] - air_column


@dataclass
class AirReference:
    """Per time step: the dry cell under the roof used as the gauge reference, and its pressure."""

    t: np.ndarray
    p: np.ndarray  # (n_t,) p in the chosen cell
    xy: np.ndarray  # (n_t, 2) tank-frame centre of the chosen cell
    alpha: np.ndarray  # (n_t,) alpha.water in the chosen cell
    moved: int  # steps where the pressure reference cell itself was wet

    @property
    def wet_steps(self) -> int:
        """Steps where no sampled cell under the roof was dry (the reference is then uncertain)."""
        return int(np.sum(self.alpha >= DRY_ALPHA))


def air_reference(rc: RenderedCase) -> AirReference:
    """Choose, each step, the first dry ullage cell (the pRef cell while it is dry), else the driest."""
    t, p = read_probe_file(rc.path / "postProcessing" / "ullage", "p")
    ta, a = read_probe_file(rc.path / "postProcessing" / "ullage", "alpha.water")
    n = min(len(t), len(ta))
    t, p, a = t[:n], p[:n], a[:n]
    dry = a < DRY_ALPHA
    choice = np.where(dry.any(axis=1), np.argmax(dry, axis=1), np.argmin(a, axis=1))
    rows = np.arange(n)
    return AirReference(t, p[rows, choice], np.asarray(rc.ullage)[choice], a[rows, choice],
                        moved=int(np.sum(choice != 0)))


def wall_pressure(rc: RenderedCase, case: Case, motion: TankMotion) -> tuple[np.ndarray, np.ndarray]:
    """(t, gauge pressure[n_t, n_probes]) at the case's probes, every interFoam time step."""
    series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for group in rc.wall_groups:
        series[group] = read_probe_file(rc.path / "postProcessing" / group, "p")
    air = air_reference(rc)
    n = min([len(t) for t, _ in series.values()] + [len(air.t)])
    t = air.t[:n]
    for name, (tg, _) in series.items():
        if not np.allclose(tg[:n], t, rtol=0, atol=1e-9):
            raise SolverFailure(f"probe output of {name} is not on the same time steps as the ullage's")
    values = np.empty((n, len(rc.probes)))
    for k, pr in enumerate(rc.probes):
        cols = series[pr.group][1][:n]
        values[:, k] = (1.0 - pr.weight) * cols[:, pr.columns[0]] + pr.weight * cols[:, pr.columns[1]]
    probe_xy = np.array([[p.x, p.y] for p in case.probes])
    gauge = gauge_pressure(values, t, probe_xy, air.p[:n], air.xy[:n], motion)
    return t, gauge


def ullage_summary(rc: RenderedCase) -> dict:
    """How the air reference fared: wetting of the pRef cell, steps with no dry cell under the roof."""
    try:
        air = air_reference(rc)
    except SolverFailure:
        return {}
    return {"ullage_cells": len(rc.ullage), "ullage_reference_moved_steps": air.moved,
            "ullage_no_dry_cell_steps": air.wet_steps,
            "ullage_max_alpha": float(np.max(air.alpha)) if len(air.alpha) else float("nan")}


# --------------------------------------------------------------------------------------------
# time directories, mesh motion
# --------------------------------------------------------------------------------------------


def time_directories(case_dir: Path) -> dict[float, Path]:
    out = {}
    for d in Path(case_dir).iterdir():
        if not d.is_dir():
            continue
        try:
            out[float(d.name)] = d
        except ValueError:
            continue
    return out


def time_directory(case_dir: Path, t: float) -> Path:
    dirs = time_directories(case_dir)
    if dirs:
        best = min(dirs, key=lambda s: abs(s - t))
        if abs(best - t) <= 1e-6 * max(1.0, abs(t)):
            return dirs[best]
    raise SolverFailure(f"interFoam wrote no time directory for t = {t:g} s in {case_dir}",
                        time=t)


def mesh_motion_error(rc: RenderedCase, motion: TankMotion, t: float) -> float:
    """Largest distance (m) between the mesh points written at t and motion.py's tank_to_lab."""
    if rc.motion_kind == "static":
        return 0.0
    points_t = time_directory(rc.path, t) / "polyMesh" / "points"
    if not points_t.is_file():
        raise SolverFailure(f"no moved mesh points {points_t}", time=t)
    p0 = read_foam_list(rc.path / "constant" / "polyMesh" / "points", "vector")
    pt = read_foam_list(points_t, "vector")
    r = motion.lab_to_tank(p0[:, :2], 0.0)  # undisplaced mesh = the pose at t = 0
    return float(np.max(np.linalg.norm(pt[:, :2] - motion.tank_to_lab(r, t), axis=1)))


# --------------------------------------------------------------------------------------------
# free surface
# --------------------------------------------------------------------------------------------


def read_cells(case_dir: Path, t: float):
    """pyvista UnstructuredGrid of the internal mesh (moved, lab frame) with its fields at time t."""
    import pyvista as pv

    foam = Path(case_dir) / FOAM_FILE
    foam.touch()
    reader = pv.POpenFOAMReader(str(foam))
    times = np.asarray(reader.time_values, dtype=float)
    if times.size == 0:
        raise SolverFailure(f"pyvista finds no time directories in {case_dir}", time=t)
    k = int(np.argmin(np.abs(times - t)))
    if abs(times[k] - t) > 1e-6 * max(1.0, abs(t)):
        raise SolverFailure(f"pyvista finds no time {t:g} s in {case_dir} (has {times.tolist()[:8]}...)", time=t)
    reader.set_active_time_value(float(times[k]))
    reader.cell_to_point_creation = False
    data = reader.read()
    grid = data["internalMesh"]
    if "alpha.water" not in grid.cell_data:
        raise SolverFailure(f"no alpha.water at t = {t:g} s in {case_dir}", time=t)
    return grid


def tank_frame_alpha(grid, mesh: FoamMesh, motion: TankMotion, t: float) -> np.ndarray:
    """alpha.water as an (ny, nx) array on the tank-frame cell grid; checks where each cell landed."""
    centres_lab = np.asarray(grid.cell_centers().points)[:, :2]
    centres = motion.lab_to_tank(centres_lab, t)
    alpha = np.asarray(grid.cell_data["alpha.water"], dtype=float)
    i = np.floor(centres[:, 0] / mesh.dx).astype(int)
    j = np.floor(centres[:, 1] / mesh.dy).astype(int)
    ok = (i >= 0) & (i < mesh.nx) & (j >= 0) & (j < mesh.ny)
    expect = np.column_stack([(i + 0.5) * mesh.dx, (j + 0.5) * mesh.dy])
    off = np.max(np.abs(centres - expect)) if ok.all() else np.inf
    if len(alpha) != mesh.n_cells or not ok.all() or off > 1e-3 * min(mesh.dx, mesh.dy):
        raise SolverFailure(f"the mesh read back at t = {t:g} s does not sit where motion.py puts the tank "
                            f"(cells {len(alpha)}/{mesh.n_cells}, worst offset {off:.3g} m)", time=t)
    field = np.full((mesh.ny, mesh.nx), np.nan)
    field[j, i] = alpha
    if np.isnan(field).any():
        raise SolverFailure(f"cells read back at t = {t:g} s do not cover the tank grid", time=t)
    return field


def surface_polylines(alpha: np.ndarray, mesh: FoamMesh, level: float = 0.5) -> list[np.ndarray]:
    """The alpha = level contour of a cell-centred (ny, nx) field, as ordered tank-frame polylines."""
    import contourpy

    padded = np.pad(alpha, 1, mode="edge")  # wall values = the next cell's (zeroGradient)
    xc = np.concatenate([[0.0], (np.arange(mesh.nx) + 0.5) * mesh.dx, [mesh.length]])
    yc = np.concatenate([[0.0], (np.arange(mesh.ny) + 0.5) * mesh.dy, [mesh.height]])
    gen = contourpy.contour_generator(xc, yc, padded, line_type=contourpy.LineType.Separate)
    return [np.asarray(line, dtype=float) for line in gen.lines(level) if len(line) >= 2]


#: VTK's cell type number of a hexahedron (pyvista's cells_dict keys)
CELL_HEXAHEDRON = 12


def write_grid_snapshot(grid, motion: TankMotion, t: float, snapshot_dir: Path) -> Path | None:
    """The cells at time t in the tank frame as the run's field snapshot (workbench.rundir.snapshots):
    gauge pressure, velocity relative to the tank, alpha.water as the water fraction.

    Gauge: p minus p in the highest dry cell (alpha.water < 0.01; 0 if every cell is wet), the
    probes' reference without its air column (rho_air / rho_w = 0.1 % of the water's pressures).
    None (nothing written) for a mesh of other cells or without p and U (t = 0: the case's 0/ holds no
    p before the first step): the surface is the record then."""
    if not {"p", "U", "alpha.water"} <= set(grid.cell_data) or set(grid.cells_dict) != {CELL_HEXAHEDRON}:
        return None
    pts = np.asarray(grid.points, dtype=float).copy()
    pts[:, :2] = motion.lab_to_tank(pts[:, :2], t)
    hexahedra = np.asarray(grid.cells_dict[CELL_HEXAHEDRON], dtype=np.int64)
    alpha = np.clip(np.asarray(grid.cell_data["alpha.water"], dtype=float), 0.0, 1.0)
    p = np.asarray(grid.cell_data["p"], dtype=float)
    centres = motion.lab_to_tank(np.asarray(grid.cell_centers().points)[:, :2], t)
    dry = alpha < 0.01
    reference = float(p[dry][np.argmax(centres[dry, 1])]) if dry.any() else 0.0
    U = np.asarray(grid.cell_data["U"], dtype=float)
    velocity = motion.velocity_to_tank(centres, U[:, :2], t)
    return write_cell_field(snapshot_dir, t, pts, hexahedra, p - reference, velocity, alpha,
                            extra={"p_openfoam": p})
