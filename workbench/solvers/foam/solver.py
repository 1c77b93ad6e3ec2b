"""OpenFOAM interFoam (solver ``openfoam``): the independent cross-check.

Method. interFoam (OpenFOAM v1912, Debian's build) solves the incompressible two-phase
Navier-Stokes equations for water and air with one momentum equation, a volume-of-fluid phase
fraction alpha.water advected by MULES with interface compression, and the pressure in the form
p_rgh = p - rho g.x (PIMPLE, here PISO-like: one outer, ``n_correctors`` pressure corrections).
Where it solves depends on the motion (setting ``frame``, default ``auto``):

- a translating tank (sway, translation tables): the LAB frame, the whole mesh moving rigidly with
  the tank (``dynamicMotionSolverFvMesh`` + ``solidBody``: ``oscillatingLinearMotion`` for a sway,
  ``tabulated6DoFMotion`` from a table written from :mod:`workbench.model.motion` otherwise);
- a rotating tank (roll, tables with an angle): the TANK frame, a static mesh with the motion as
  body forces (``tabulatedAccelerationSource``: g - a, Euler, centrifugal and Coriolis terms from
  the same motion module), because v1912's interFoam grows an odd-even mode on a rotating mesh
  (docs/openfoam.md).

Either way interFoam sees the same motion as the in-house solvers, which work in the tank frame
with the equivalent body force. The paper's equations are not used here: this leg is the reference
the paper's methods (MPS, level set) are held against.

Case set-up (see :mod:`workbench.foam.render`): one block of ~``resolution`` cells, one cell thick
(front/back ``empty``, four ``wall`` patches); water from the case's boxes with exact cell
fractions; air 1 kg/m3, 1.48e-5 m2/s; the fluid at rest relative to the tank at t = 0, i.e.
U(0) = the tank's velocity field (sway: (A omega, 0, 0)); adjustable time step with ``max_courant``
(1.0) and ``max_alpha_courant`` (0.5), at most the probe interval; p pinned in a cell under the roof (the ullage).

Output. Wall pressure every time step from ``patchProbes`` (face values of p on the wall, two faces
bracketing each probe, interpolated to it; the faces move with the mesh), made gauge by removing the
air pressure in a dry cell under the roof (readback.gauge_pressure), resampled to the case's probe interval. At the snapshot
times: the alpha = 0.5 contour in the tank frame (``snapshots/surface_t*.csv/.vtu``) and the cells
(the field snapshot ``snapshots/field_t*.vtu``: gauge pressure, velocity relative to the tank,
alpha.water as the water fraction). The rendered case, its logs (``log.*``) and the OpenFOAM output stay in
the run directory, so the case can be inspected or rerun by hand.

Cost: ~ cells x steps; Case 1 at 5 mm (28 800 cells) needs about 10^4 steps for 10 s.
"""

from __future__ import annotations

import shutil
import time
from typing import Any

import numpy as np

from workbench.model.case import Case
from workbench.errors import SolverFailure
from workbench.model.motion import TankMotion
from workbench.rundir.snapshots import write_surface
from workbench.solvers.base import Solver, SolverResult, ensemble_member
from workbench.solvers.settings import SettingTable, choice, integer, number, positive, resolution, text
from workbench.solvers.perturbation import SURFACE_FRACTION, SURFACE_MODES, surface_displacement, water_height
from workbench.solvers.threads import idle_cores
from . import readback
from .environment import openfoam_version, require_openfoam
from .execute import FoamCommand, InterFoamLog, available_cores
from .mesh import FoamMesh
from .motion_tables import FRAMES
from .render import (DEFAULT_TEMPLATE, MOMENTUM_CONVECTION, RenderedCase, move_points_to_start_pose, render_case,
                     template_dir, template_hash, write_initial_water)

#: mesh points must follow motion.py this closely (m)
MESH_MOTION_TOLERANCE = 1e-6


class OpenFOAMSolver(Solver):
    name = "openfoam"
    description = ("OpenFOAM v1912 interFoam (VOF): a mesh moving with a translating tank, a static tank-frame "
                   "mesh with the motion as body forces for a rotating one")
    #: 2: maxCo 1.0 (was 0.5): 16-23 % fewer steps at 10 mm, the answers within their scatter (docs/openfoam.md)
    version = "2"
    plan_order = 50
    report_order = 40
    reference_rank = 10
    colour = "tab:red"
    settings = SettingTable(
        resolution({"default": 0.005, "quick": 0.01}, "cell size (square cells, rounded to fit the tank)"),
        # the quick profile too: at 10 mm two ranks gave 1.1-1.6x a run (1.19x over the quick plan's
        # interFoam runs), the first impacts within 1.5 standard deviations of the serial runs'
        # ensemble (docs/openfoam.md, "Both cores in the quick profile")
        integer("processes", 0, "MPI processes for interFoam: 0 = the idle cores at the start (all on a quiet "
                "machine), 1 = serial (no decomposition)", minimum=0),
        # the interface Courant number (0.5) and the probe interval then bind: the same answers in
        # fewer steps (docs/openfoam.md, "Fewer time steps")
        number("max_courant", 1.0, "maxCo of the adjustable time step", minimum=0.0, maximum=5.0, minimum_open=True),
        number("max_alpha_courant", 0.5, "maxAlphaCo (interface Courant number) of the adjustable time step",
               minimum=0.0, maximum=5.0, minimum_open=True),
        positive("max_delta_t", lambda case, profile: float(case.run.probe_interval), "largest time step", "s",
                 default_text="the case's probe interval"),
        integer("n_correctors", 3, "PIMPLE pressure correctors per time step (nCorrectors)", minimum=1, maximum=20),
        number("surface_tension", 0.0, "water-air surface tension sigma (0: none, as in the in-house solvers)", "N/m",
               minimum=0.0),
        text("template", DEFAULT_TEMPLATE, "template tree: a name under workbench/solvers/foam/templates/ "
             "(sloshing2D) or the path of your own tree"),
        number("timeout", 0.0, "wall-time limit for interFoam (0 = none); a run that exceeds it fails", "s",
               minimum=0.0),
        choice("momentum_convection", "auto", tuple(MOMENTUM_CONVECTION), "div(rhoPhi,U): linearUpwind (second "
               "order), upwind (first order) or auto = linearUpwind, except upwind on a rotating mesh (frame = lab "
               "with a rolling tank)"),
        choice("frame", "auto", FRAMES, "where interFoam solves: lab = a mesh moving with the tank, tank = a static "
               "mesh with the motion as body forces (tabulatedAccelerationSource), auto = tank for a rotating tank, "
               "lab for a translating one (docs/openfoam.md)"),
    )

    ensemble_perturbation = (f"the top of the initial water raised by a smooth random function of x (the first "
                             f"{SURFACE_MODES} cosine modes of the tank length, random amplitudes and phases from "
                             f"the seed), written as exact cell fractions of alpha.water: the free surface displaced "
                             f"by at most {SURFACE_FRACTION:g} of the water's height")

    def perturbation(self, case: Case, settings: dict[str, Any]) -> str:
        a = SURFACE_FRACTION * water_height(case)
        return (f"{self.ensemble_perturbation}, i.e. at most {a * 1e3:.3g} mm "
                f"({a / settings['resolution']:.2%} of a cell)")

    def resolve_settings(self, case: Case, overrides: dict[str, Any] | None = None,
                         profile: str = "default") -> dict[str, Any]:
        """The defaults plus a hash of the template tree, so that editing a template is a new run."""
        settings = super().resolve_settings(case, overrides, profile)
        settings["template_sha256"] = template_hash(template_dir(settings["template"]))
        return settings

    def check_case(self, case: Case) -> None:
        require_openfoam()

    def check_settings(self, case: Case, settings: dict[str, Any]) -> None:
        FoamMesh.for_case(case, settings["resolution"])  # a cell size the tank can take

    #: cells of the one-cell-thick mesh: interFoam holds ~1 kB a cell, so 4 million is ~4 GB
    max_elements = 4_000_000
    element_name = "cells"

    def element_count(self, case: Case, settings: dict[str, Any]) -> int:
        nx, ny = FoamMesh.cells_for(case, settings["resolution"])
        return nx * ny

    def bench_settings(self, case: Case) -> list[tuple[str, dict[str, Any]]]:
        return [("serial", {"processes": 1}), ("parallel", {"processes": 0})]

    # ------------------------------------------------------------------------------------------

    def run(self, case: Case, settings: dict, run_dir, progress) -> SolverResult:
        require_openfoam()
        motion = TankMotion.from_case(case)
        # 0: the cores idle at the start (all of them on a quiet machine): MPI ranks that share a
        # core with another job spin and stall every step (docs/openfoam.md, Limitations)
        processes = settings["processes"] or idle_cores(available_cores())
        path = run_dir.path
        rc = render_case(case, settings, path, processes=processes)
        # the mesh moves with the tank (lab frame) or not at all (tank frame); the probes' gauge
        # reference always uses the tank-frame body force of the real motion
        mesh_motion = rc.mesh_motion
        (path / readback.FOAM_FILE).touch()
        phases: dict[str, float] = {}

        progress.message(f"meshing {rc.mesh.nx} x {rc.mesh.ny} cells (blockMesh, setFields)")
        phases["blockMesh"] = FoamCommand(path, ["blockMesh"]).run()
        phases["setFields"] = FoamCommand(path, ["setFields"]).run()
        member, seed = ensemble_member(settings)
        shift = None
        if member:  # an ensemble member: the water's top displaced by a negligible smooth random amount
            x_centres = (np.arange(rc.mesh.nx) + 0.5) * rc.mesh.dx
            shift = surface_displacement(x_centres, case.tank.length, SURFACE_FRACTION * water_height(case), seed)
        water = write_initial_water(rc, case, shift)
        if rc.initial_pose_moved:
            move_points_to_start_pose(rc, motion)
        if processes > 1:
            phases["decomposePar"] = FoamCommand(path, ["decomposePar", "-force"]).run()
            argv = ["mpirun", "--oversubscribe", "-np", str(processes), "interFoam", "-parallel"]
        else:
            argv = ["interFoam"]

        log = InterFoamLog(progress, max_delta_t=settings["max_delta_t"])
        solve = FoamCommand(path, argv, name="interFoam", timeout=settings["timeout"])
        try:
            phases["interFoam"] = solve.run(on_line=log, failure_time=lambda: log.time,
                                            failure_step=lambda: log.steps, abort_reason=log.stalled)
        except SolverFailure:
            _push_probes(rc, case, motion, run_dir, quiet=True)  # keep the samples reached
            raise
        _push_probes(rc, case, motion, run_dir)

        wanted = sorted(set(case.run.snapshot_times) | {case.run.end_time})
        if processes > 1:
            names = _time_names(path / "processor0", [t for t in wanted if t > 0])
            progress.message(f"reconstructPar for t = {', '.join(names)} s")
            t0 = time.perf_counter()
            FoamCommand(path, ["reconstructPar", "-time", ",".join(names)]).run()
            phases["reconstructPar"] = time.perf_counter() - t0
            for d in path.glob("processor*"):
                shutil.rmtree(d)

        t0 = time.perf_counter()
        progress.message(f"reading back {len(case.run.snapshot_times)} snapshots, checking the mesh motion")
        motion_error = 0.0
        for t in wanted:
            if t > 0:
                motion_error = max(motion_error, readback.mesh_motion_error(rc, mesh_motion, t))
        if motion_error > MESH_MOTION_TOLERANCE:
            raise SolverFailure(f"the mesh moved up to {motion_error:.3g} m away from motion.py's tank position "
                                f"(allowed {MESH_MOTION_TOLERANCE:g} m)")
        for t in case.run.snapshot_times:
            _write_snapshot(rc, mesh_motion, run_dir, t)
        phases["readback"] = time.perf_counter() - t0

        return SolverResult(
            steps=log.steps,
            counts={"cells": rc.mesh.n_cells},
            resolution=settings["resolution"],
            details=_details(rc, settings, processes, log, phases, water, motion_error),
        )


# --------------------------------------------------------------------------------------------


def _push_probes(rc: RenderedCase, case: Case, motion: TankMotion, run_dir, quiet: bool = False) -> None:
    """Resample the wall pressure onto the case's sample times (t = 0 takes the first step's value)."""
    try:
        t, p = readback.wall_pressure(rc, case, motion)
    except SolverFailure:
        if quiet:
            return
        raise
    if len(t) == 0:
        return
    if t[0] > 0.0:
        # the fluid starts at rest relative to the tank: the first step's (hydrostatic) value
        # stands for t = 0, as the in-house solvers' samplers do
        t = np.concatenate([[0.0], t])
        p = np.vstack([p[:1], p])
    run_dir.sampler.push_series(t, p)


def _time_names(proc_dir, times: list[float]) -> list[str]:
    dirs = readback.time_directories(proc_dir)
    names = []
    for t in times:
        best = min(dirs, key=lambda s: abs(s - t)) if dirs else None
        if best is None or abs(best - t) > 1e-6 * max(1.0, t):
            raise SolverFailure(f"interFoam wrote no time directory for t = {t:g} s in {proc_dir}", time=t)
        names.append(dirs[best].name)
    return names


def _write_snapshot(rc: RenderedCase, motion: TankMotion, run_dir, t: float) -> None:
    grid = readback.read_cells(rc.path, t)
    alpha = readback.tank_frame_alpha(grid, rc.mesh, motion, t)
    write_surface(run_dir.snapshot_dir, t, readback.surface_polylines(alpha, rc.mesh))
    readback.write_grid_snapshot(grid, motion, t, run_dir.snapshot_dir)


def _details(rc: RenderedCase, settings: dict, processes: int, log: InterFoamLog, phases: dict,
             water: dict, motion_error: float) -> dict:
    d = {
        "openfoam_version": openfoam_version(),
        "application": "interFoam",
        "processes": processes,
        "time_steps": log.steps,
        "mesh": {"nx": rc.mesh.nx, "ny": rc.mesh.ny, "dx": rc.mesh.dx, "dy": rc.mesh.dy},
        "frame": rc.frame,
        "motion_function": {"static": "staticFvMesh", "oscillatingLinear": "oscillatingLinearMotion",
                            "tabulated": "tabulated6DoFMotion"}[rc.motion_kind],
        "mesh_motion_max_error_m": motion_error,
        "momentum_convection": rc.momentum_scheme,
        "max_courant_seen": log.max_courant,
        "last_delta_t": log.delta_t,
        "wall_s": {k: round(v, 3) for k, v in phases.items()},
        "template": str(rc.template),
        "pressure": "patchProbes of p on the wall faces bracketing each probe, linear along the wall, "
                    "minus the air pressure in a dry cell under the roof (gauge)",
        **readback.ullage_summary(rc),
        **water,
    }
    if rc.acceleration is not None:
        d.update(body_force="tabulatedAccelerationSource", acceleration_table_step_s=rc.acceleration.step,
                 acceleration_table_rows=len(rc.acceleration.times))
    if rc.table is not None:
        d.update(motion_table_step_s=rc.table.step, motion_table_rows=len(rc.table.times),
                 motion_table_max_error_m=rc.table.max_error, initial_pose_moved=rc.initial_pose_moved)
    return d


def mesh_motion_check(case: Case, dest, times, resolution: float = 0.05, delta_t: float = 0.005) -> dict[float, float]:
    """Move the rendered mesh with ``moveDynamicMesh`` (no flow) and measure it against motion.py.

    Returns, for each of ``times`` (> 0), the largest distance in m between the mesh points OpenFOAM
    wrote at that time and ``TankMotion.tank_to_lab`` of the undisplaced points. Cheap (a coarse
    mesh, no flow solve): it proves that the dynamicMeshDict and the motion table move the tank
    exactly as the in-house solvers' frame transforms say.
    """
    from dataclasses import replace
    from pathlib import Path

    require_openfoam()
    times = sorted(float(t) for t in times if t > 0)
    end = max(times)
    case = replace(case, run=replace(case.run, end_time=end, snapshot_times=tuple(times)))
    case = case.with_end_time(end)
    solver = OpenFOAMSolver()
    # the lab frame's moving mesh is what this checks (a rotating tank would otherwise get the
    # static tank-frame mesh by default)
    settings = solver.resolve_settings(case, {"resolution": resolution, "max_delta_t": delta_t, "processes": 1,
                                              "frame": "lab"})
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    rc = render_case(case, settings, dest, initial_delta_t=delta_t)
    motion = TankMotion.from_case(case)
    FoamCommand(dest, ["blockMesh"]).run()
    if rc.initial_pose_moved:
        move_points_to_start_pose(rc, motion)
    FoamCommand(dest, ["moveDynamicMesh"]).run()
    return {t: readback.mesh_motion_error(rc, motion, t) for t in times}
