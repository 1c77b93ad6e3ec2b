"""Rendering a Case into an interFoam case directory (the template tree ``templates/sloshing2D``, package data).

Everything the OpenFOAM case needs that depends on the Case is put together here, from the pieces of
its own modules:

- the mesh (:mod:`.mesh`): one block, ``nx x ny x 1`` cells of about ``resolution`` (the tank frame at rest);
- the motion (:mod:`.motion_tables`): ``oscillatingLinearMotion`` for sway (amplitude (A 0 0), omega =
  2 pi / T), else ``tabulated6DoFMotion`` with a table sampled from
  :class:`~workbench.model.motion.TankMotion` so finely that OpenFOAM's Catmull-Rom interpolation of it
  stays within ``TABLE_TOLERANCE`` of the spline; or, in the tank frame (the default for a rotating
  tank, :func:`~.motion_tables.frame_for`), a static mesh and a ``tabulatedAccelerationSource`` table
  whose body force is motion.py's at every point;
- the initial water as exact cell area fractions of the case's boxes, and the initial velocity
  (the tank's own velocity field at t = 0: fluid at rest relative to the tank);
- the wall probes: two wall faces bracketing each case probe (patchProbes samples face values);
- the pressure reference (ullage): p is pinned in the cell just under the roof, mid-tank, and the
  air pressure is also sampled at a few more cells under the roof, so that the gauge reference can
  move to a dry one when a splash wets the first.

The template files are Jinja2 text with a ``foam`` filter for numbers (shortest exact repr) and a
``vec`` filter for vectors (:mod:`.foamfile`, which also reads fields back); undefined names are
errors, so a template and its context cannot drift apart silently.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from workbench.model.case import Case
from workbench.errors import InputError, SolverFailure, WorkbenchError
from workbench.model.motion import TankMotion

from .foamfile import foam_number, foam_scalar_list, foam_vector, foam_vector_list, read_foam_list
from .mesh import FoamMesh, WallProbe, ullage_points, wall_probes
from .motion_tables import (ACCELERATION_FILE, TABLE_FILE, AccelerationTable, MotionTable, at_rest_at_start,
                            build_acceleration_table, build_motion_table, frame_for, motion_kind)

#: the template trees shipped with the package (package data: found by editable and plain installs)
TEMPLATE_ROOT = Path(__file__).resolve().parent / "templates"
DEFAULT_TEMPLATE = "sloshing2D"
#: air as the issue fixes it (kg/m3, m2/s)
AIR_DENSITY = 1.0
AIR_VISCOSITY = 1.48e-5
#: pressure pinned in the reference (ullage) cell; probes subtract it (Pa)
P_REF = 0.0


# --------------------------------------------------------------------------------------------
# the whole case
# --------------------------------------------------------------------------------------------


@dataclass
class RenderedCase:
    """What the runner and the reader need to know about a rendered case."""

    path: Path
    mesh: FoamMesh
    probes: list[WallProbe]
    ullage: np.ndarray  # (k, 2) tank frame; ullage[0] is the pressure reference cell
    motion_kind: str
    initial_pose_moved: bool  # mesh points moved to the t = 0 pose (table not starting at rest)
    table: MotionTable | None
    snapshot_times: tuple[float, ...]
    template: Path
    template_sha256: str
    momentum_scheme: str  # the div(rhoPhi,U) entry written (momentum_scheme_for)
    frame: str = "lab"  # "lab" (moving mesh) or "tank" (static mesh, body forces): frame_for
    #: how the mesh moves: the case's motion (lab frame) or none (tank frame); maps the mesh read
    #: back to the tank frame
    mesh_motion: TankMotion | None = None
    acceleration: AccelerationTable | None = None  # the tank frame's table
    files: list[str] = field(default_factory=list)

    @property
    def wall_groups(self) -> list[str]:
        return list(dict.fromkeys(p.group for p in self.probes))


def template_dir(name: str) -> Path:
    """The template tree: a name under the package's templates/ or a path to a user's own tree."""
    p = Path(name).expanduser()
    candidates = [p] if (p.is_absolute() or "/" in name) else [TEMPLATE_ROOT / name]
    for c in candidates:
        if (c / "system" / "controlDict").is_file():
            return c.resolve()
    if not TEMPLATE_ROOT.is_dir():
        raise WorkbenchError(f"the OpenFOAM template trees {TEMPLATE_ROOT} are missing from the installed "
                             "package (reinstall it: pip install .)")
    known = sorted(d.name for d in TEMPLATE_ROOT.iterdir() if (d / "system" / "controlDict").is_file())
    raise InputError(None, "--set template", f"no OpenFOAM template tree {name!r} (needs system/controlDict)",
                     f"{', '.join(known)} (in {TEMPLATE_ROOT}) or the path of a template tree")


def template_hash(root: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


def _jinja_env(root: Path) -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(root)), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True, autoescape=False)
    env.filters["foam"] = foam_number
    env.filters["vec"] = foam_vector
    return env


#: momentum convection choices (div(rhoPhi,U)); "auto" picks by the motion (momentum_scheme_for)
MOMENTUM_CONVECTION = {"linearUpwind": "Gauss linearUpwind grad(U)", "upwind": "Gauss upwind", "auto": None}


def momentum_scheme_for(setting: str, motion: TankMotion, frame: str = "lab") -> str:
    """The div(rhoPhi,U) entry for the ``momentum_convection`` setting.

    auto: second order (linearUpwind), except on a rotating mesh (a rotating tank forced into the
    lab frame with ``frame = lab``), where first-order upwind postpones the instability that
    frame_for describes (SPHERIC Test 10 at 10 mm: from t = 2.29 to 4.91 s; docs/openfoam.md).
    """
    if setting == "auto":
        setting = "upwind" if (frame == "lab" and motion.rotates) else "linearUpwind"
    return MOMENTUM_CONVECTION[setting]


def render_case(case: Case, settings: dict, dest: Path, processes: int = 1,
                initial_delta_t: float | None = None) -> RenderedCase:
    """Render the template tree for ``case`` into ``dest`` (the run directory) for ``processes`` MPI ranks.

    ``initial_delta_t`` is the first time step (default: 1e-4 s or max_delta_t if smaller).
    """
    root = template_dir(settings["template"])
    mesh = FoamMesh.for_case(case, settings["resolution"])
    motion = TankMotion.from_case(case)
    frame = frame_for(settings["frame"], motion)
    end = case.run.end_time
    gravity = np.array([0.0, -case.gravity])
    # the tank frame: a static mesh at the tank's own coordinates, the motion in the body force
    mesh_motion = TankMotion.at_rest(case) if frame == "tank" else motion
    kind = "static" if frame == "tank" else motion_kind(case)
    moved_start = kind == "tabulated" and not at_rest_at_start(motion)
    table = build_motion_table(motion, case, end) if kind == "tabulated" else None
    acceleration = (build_acceleration_table(motion, gravity, end, min(1e-3, case.run.probe_interval))
                    if frame == "tank" and case.motion.type != "none" else None)

    def lab0(points):  # tank frame -> the undisplaced mesh (the pose at t = 0)
        return mesh_motion.tank_to_lab(np.asarray(points, dtype=float), 0.0)

    probes = wall_probes(case, mesh)
    groups: dict[str, dict] = {}
    for p in probes:
        g = groups.setdefault(p.group, {"name": p.group, "patch": p.wall, "points": []})
        g["points"].extend(lab0(np.array(p.faces)))
    ullage_tank = ullage_points(mesh)

    centres = mesh.cell_centres()
    u0 = mesh_motion.tank_point_velocity(centres, 0.0)
    if np.allclose(u0, u0[0], rtol=0, atol=1e-15):
        initial_velocity = f"uniform {foam_vector(u0[0])}"
        velocity_note = f"uniform {foam_vector(u0[0])} m/s"
    else:
        initial_velocity = foam_vector_list(u0)
        velocity_note = "rigid-body velocity of the tank at each cell centre"
    wall_velocity = mesh_motion.velocity(0.0)

    snaps = []
    for k, t in enumerate(case.run.snapshot_times):
        if t <= 0.0 or t >= end - 1e-12:
            continue  # t = 0 is the initial state, end_time the final write: both written anyway
        snaps.append({"name": f"snapshot{k}", "time": t, "time_end": t + 0.25 * min(
            [case.run.probe_interval] + [abs(t - s) for s in case.run.snapshot_times if s != t])})

    momentum_scheme = momentum_scheme_for(settings["momentum_convection"], motion, frame)
    mctx: dict[str, Any] = {"kind": kind, "frame": frame}
    if kind == "oscillatingLinear":
        mctx.update(amplitude=(case.motion.amplitude, 0.0), omega=2.0 * math.pi / case.motion.period)
    elif kind == "tabulated":
        mctx.update(cofg=table.cofg, table_file=TABLE_FILE, table_step=table.step, table_error=table.max_error)

    context = {
        "case_name": case.name,
        "length": mesh.length, "height": mesh.height, "nx": mesh.nx, "ny": mesh.ny,
        "dx": mesh.dx, "dy": mesh.dy, "z0": -0.5 * mesh.dz, "z1": 0.5 * mesh.dz,
        "boxes": [{"lo": (b.x[0], b.y[0], -mesh.dz), "hi": (b.x[1], b.y[1], mesh.dz)} for b in case.water.boxes],
        "processes": max(1, int(processes)),
        "end_time": end,
        "delta_t0": initial_delta_t or min(settings["max_delta_t"], 1e-4),
        "max_courant": settings["max_courant"],
        "max_alpha_courant": settings["max_alpha_courant"],
        "max_delta_t": settings["max_delta_t"],
        "wall_probes": list(groups.values()),
        "ullage": {"name": "ullage", "reference": lab0(ullage_tank[0]), "points": list(lab0(ullage_tank))},
        "snapshots": snaps,
        "momentum_scheme": momentum_scheme,
        "interface_compression": 1.0,
        "n_correctors": settings["n_correctors"],
        "p_ref": P_REF,
        "motion": mctx,
        "motion_description": motion.describe(),
        "acceleration": (None if acceleration is None else
                         {"file": ACCELERATION_FILE, "rows": len(acceleration.times), "step": acceleration.step}),
        "gravity_vector": gravity,
        "water_rho": case.fluid.density, "water_nu": case.fluid.kinematic_viscosity,
        "air_rho": AIR_DENSITY, "air_nu": AIR_VISCOSITY,
        "surface_tension": settings["surface_tension"],
        "initial_velocity": initial_velocity,
        "initial_velocity_note": velocity_note,
        "wall_velocity": wall_velocity,
    }

    env = _jinja_env(root)
    dest = Path(dest)
    written = []
    for src in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = src.relative_to(root).as_posix()
        out = dest / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        try:
            text = env.get_template(rel).render(template_file=rel, **context)
        except jinja2.TemplateError as err:
            where = f"{rel}" + (f", line {err.lineno}" if getattr(err, "lineno", None) else "")
            raise SolverFailure(f"template {root / rel}: {where}: {err}") from None
        out.write_text(text, encoding="utf-8")
        written.append(rel)
    if table is not None:
        (dest / "constant" / TABLE_FILE).write_text(table.text(), encoding="utf-8")
        written.append(f"constant/{TABLE_FILE}")
    if acceleration is not None:
        (dest / "constant" / ACCELERATION_FILE).write_text(acceleration.text(), encoding="utf-8")
        written.append(f"constant/{ACCELERATION_FILE}")
    return RenderedCase(path=dest, mesh=mesh, probes=probes, ullage=ullage_tank, motion_kind=kind,
                        initial_pose_moved=moved_start, table=table,
                        snapshot_times=tuple(s["time"] for s in snaps), template=root,
                        template_sha256=template_hash(root), momentum_scheme=momentum_scheme, frame=frame,
                        mesh_motion=mesh_motion, acceleration=acceleration, files=written)


# --------------------------------------------------------------------------------------------
# after blockMesh / setFields
# --------------------------------------------------------------------------------------------




def write_initial_water(rc: RenderedCase, case: Case, top_shift: np.ndarray | None = None) -> dict:
    """Replace setFields' 0/1 marking by exact area fractions; check setFields saw the same cells.
    ``top_shift`` (m, per cell column) displaces the water's top (an ensemble member).

    Returns the initial water area (m2) as set and as the case defines it.
    """
    path = rc.path / "0" / "alpha.water"
    set_by_setfields = read_foam_list(path) if "nonuniform" in path.read_text(encoding="utf-8") else None
    fractions = rc.mesh.box_fractions(case.water.boxes, top_shift)
    if set_by_setfields is not None:
        if len(set_by_setfields) != rc.mesh.n_cells:
            raise SolverFailure(f"{path}: {len(set_by_setfields)} cells, the mesh has {rc.mesh.n_cells}")
        # setFields marks the cells whose centre is in a box; compare where that is unambiguous
        centres = rc.mesh.cell_centres()
        centre_in = case.water.contains(*centres.T)
        tol = 1e-9 * max(rc.mesh.length, rc.mesh.height)
        on_edge = np.zeros(len(centres), dtype=bool)
        for b in case.water.boxes:
            on_edge |= np.min(np.abs(centres[:, :1] - np.array(b.x)), axis=1) < tol
            on_edge |= np.min(np.abs(centres[:, 1:] - np.array(b.y)), axis=1) < tol
        if not np.array_equal((set_by_setfields > 0.5)[~on_edge], centre_in[~on_edge]):
            raise SolverFailure(f"{path}: setFields marked other cells than the workbench expects: "
                                 "the blockMesh cell numbering is not the one assumed (x fastest, then y)")
    text = path.read_text(encoding="utf-8")
    head, tail = text.split("internalField", 1)
    tail = tail.split(";", 1)[1]
    path.write_text(f"{head}internalField   {foam_scalar_list(fractions)};{tail}", encoding="utf-8")
    cell_area = rc.mesh.dx * rc.mesh.dy
    return {"initial_water_area_m2": float(fractions.sum() * cell_area), "case_water_area_m2": case.water.area}


def move_points_to_start_pose(rc: RenderedCase, motion: TankMotion) -> None:
    """For a table that does not start at rest: place the undisplaced mesh at the t = 0 pose."""
    path = rc.path / "constant" / "polyMesh" / "points"
    pts = read_foam_list(path, "vector")
    xy = motion.tank_to_lab(pts[:, :2], 0.0)
    text = path.read_text(encoding="utf-8")
    head = text.split("}", 1)[0] + "}\n\n"
    body = "\n".join(f"({a:.17g} {b:.17g} {c:.17g})" for (a, b), c in zip(xy, pts[:, 2]))
    path.write_text(f"{head}{len(pts)}\n(\n{body}\n)\n", encoding="utf-8")
