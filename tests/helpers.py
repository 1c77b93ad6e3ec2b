"""Helpers shared by several test modules (imported as ``from helpers import ...``, like
tests/published.py; tests/conftest.py makes fixtures of some): no test module imports from another.

- Synthetic solvers with a known answer: :class:`SeriesSolver`, :func:`series_solver`, and the
  spiky sloshing pressure of the known-answer comparisons (:func:`impact_series`, :func:`impact_solver`).
- OpenFOAM cases built in memory (:func:`make_case`, :data:`SWAY`, :data:`ROLL`, :func:`table_case`).
- MPS cases and read-outs (:func:`free_sloshing_case`, :data:`FREE_SLOSHING_SPACING`,
  :func:`dam_break_front`).
"""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np

from workbench.model.case import case_from_dict, load_case
from workbench.solvers.base import Solver, SolverResult
from workbench.solvers.settings import SettingTable, positive

# ------------------------------------------------------------------------------------------------
# synthetic solvers
# ------------------------------------------------------------------------------------------------


class _class_property:
    """A class attribute computed from the class (a subclass's own ``spacing`` gives its table)."""

    def __init__(self, f):
        self.f = f

    def __get__(self, obj, cls):
        return self.f(cls)


class SeriesSolver(Solver):
    """A solver with a known answer: its run is the series ``pressure(times, settings)`` at the
    case's sample times (one series for every probe, or one column per probe), then ``after_run``.
    Its one setting is ``resolution`` (``spacing`` by default), unused unless a subclass reads it.
    Subclasses set ``name`` and override ``pressure`` (``after_run``, ``result``, or ``run`` itself);
    :func:`series_solver` makes one of a function of the times."""

    name = "series"
    #: the default resolution (m)
    spacing = 0.01
    #: the run's element counts (meta.json)
    counts = {"cells": 1}

    @_class_property
    def settings(cls) -> SettingTable:
        """One declared setting, the resolution, its default the class's ``spacing``."""
        return SettingTable(positive("resolution", cls.spacing, "grid spacing (unused unless a subclass reads it)", "m"))

    def pressure(self, times, settings):
        raise NotImplementedError

    def after_run(self, case, settings, run_dir) -> None:
        """What the run writes besides its probes (field snapshots, tables): nothing here."""

    def result(self, times, settings) -> SolverResult:
        return SolverResult(steps=len(times), counts=dict(self.counts))

    def run(self, case, settings, run_dir, progress):
        times = run_dir.sampler.times
        p = np.asarray(self.pressure(times, settings), dtype=float)
        if p.ndim == 1:
            p = np.column_stack([p] * len(case.probes))
        run_dir.sampler.push_series(times, p)
        self.after_run(case, settings, run_dir)
        return self.result(times, settings)


def series_solver(name: str, pressure, **attributes) -> type[SeriesSolver]:
    """A :class:`SeriesSolver` class named ``name`` whose run is ``pressure(times)``; ``attributes``
    replace its class attributes (``spacing``, ``counts``, ``after_run(self, case, settings, run_dir)``)."""
    return type(f"Series_{name}", (SeriesSolver,),
                {"name": name, "pressure": lambda self, times, settings: pressure(times), **attributes})


#: (t, peak above the quiet level) of the synthetic reference's impacts
IMPACTS = [(1.2, 3000.0), (2.9, 3500.0), (4.6, 2800.0)]


def impact_series(t, scale=1.0, shift=0.0, impacts=IMPACTS, quiet=(500.0, 200.0)):
    """A quiet sloshing pressure (``quiet``: mean and amplitude, period 1.7 s) with a 4 ms Gaussian
    spike per impact of ``impacts``, each ``scale`` times as high and ``shift`` s late."""
    level, amplitude = quiet
    calm = level + amplitude * np.sin(2 * np.pi * t / 1.7)
    return calm + sum(scale * a * np.exp(-0.5 * ((t - tk - shift) / 0.004) ** 2) for tk, a in impacts)


def impact_solver(name: str, scale: float, shift: float) -> SeriesSolver:
    """A solver (an instance) whose every probe reads :func:`impact_series` (``scale``, ``shift``)."""
    return series_solver(name, lambda t: impact_series(t, scale, shift))()


# ------------------------------------------------------------------------------------------------
# OpenFOAM cases in memory
# ------------------------------------------------------------------------------------------------

SWAY = {"type": "sway", "amplitude": 0.04, "period": 1.3}
ROLL = {"type": "roll", "amplitude": 6.0, "period": 1.6, "pivot": [0.5, 0.1]}


def make_case(motion: dict, water: dict | None = None, probes=None, tank=(1.0, 0.5), end_time=0.5,
              snapshots=(0.25,)):
    """A 1 m x 0.5 m tank (``tank``) of 13 cm water moved by ``motion``, four wall probes."""
    raw = {
        "name": "unit", "gravity": 9.81,
        "tank": {"length": tank[0], "height": tank[1]},
        "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "water": water or {"depth": 0.13},
        "motion": motion,
        "probes": probes or [{"name": "P1", "x": 0.0, "y": 0.05}, {"name": "P2", "x": tank[0], "y": 0.033},
                             {"name": "B", "x": 0.4, "y": 0.0}, {"name": "T", "x": 0.61, "y": tank[1]}],
        "run": {"end_time": end_time, "probe_interval": 0.001, "snapshot_times": list(snapshots)},
    }
    return case_from_dict(raw, None)


def write_table(path, t, x, y, theta_deg):
    rows = "\n".join(f"{a:.12g},{b:.12g},{c:.12g},{d:.12g}" for a, b, c, d in zip(t, x, y, theta_deg))
    path.write_text("t_s,x_m,y_m,theta_deg\n" + rows + "\n")


def table_case(tmp_path):
    """A table motion that translates and rotates about an off-corner pivot (0.3, 0.1) and does
    not start at rest (2 degrees and 1 cm at t = 0); 1 m x 0.5 m tank, 0.9 s."""
    t = np.arange(0.0, 1.0001, 0.02)
    write_table(tmp_path / "table.csv", t, 0.05 * np.sin(3 * t) + 0.01, 0.02 * (1 - np.cos(2 * t)),
                5 * np.sin(2 * t) + 2.0)
    raw = {"name": "tab", "tank": {"length": 1.0, "height": 0.5},
           "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6}, "water": {"depth": 0.1},
           "motion": {"type": "table", "table": "table.csv", "pivot": [0.3, 0.1]},
           "probes": [{"name": "P1", "x": 0.0, "y": 0.05}],
           "run": {"end_time": 0.9, "probe_interval": 0.001}}
    return case_from_dict(raw, tmp_path / "tab.toml")


# ------------------------------------------------------------------------------------------------
# MPS cases and read-outs
# ------------------------------------------------------------------------------------------------

FREE_SLOSHING = """
name = "free_sloshing"
description = "case1's tank and layer; a 10 mm sway step over 0.5 s, then free sloshing"
[tank]
length = 1.2
height = 0.6
[fluid]
density = 998.2
kinematic_viscosity = 1.0e-6
[water]
depth = 0.12
[motion]
type = "table"
table = "step.csv"
PROBES
[run]
end_time = END
probe_interval = 0.001
"""

#: wall probes on each side (the mode-1 signal is the mean of the left ones minus the right ones)
SLOSH_PROBE_HEIGHTS = (0.02, 0.04, 0.06, 0.08)

#: spacing of the free-sloshing validation run (20 particle rows in the depth)
FREE_SLOSHING_SPACING = 0.006


def free_sloshing_case(tmp_path: Path, end_time: float, amp: float = 0.01):
    """A smooth motion table: x = A (1 - cos(pi t / tau)) / 2 for t < tau, then A; tau = 0.5 s.

    A = 10 mm gives a first-mode wave of about 4 mm (3 % of the depth: linear). Wall probes at four
    heights on each side are kept for a look at the pressures (left minus right: ~ 80 Pa of mode 1
    under ~ 300 Pa of particle noise); the period comes from the centre of mass."""
    t = np.arange(0.0, end_time + 0.05, 0.01)
    tau = 0.5
    x = np.where(t < tau, 0.5 * amp * (1 - np.cos(np.pi * t / tau)), amp)
    (tmp_path / "step.csv").write_text("t_s,x_m,y_m,theta_deg\n" + "".join(f"{a:.4f},{b:.8f},0,0\n" for a, b in zip(t, x)))
    probes = "".join(f'[[probes]]\nname = "{side}{k}"\nx = {x0}\ny = {y}\n'
                     for side, x0 in (("left", 0.0), ("right", 1.2)) for k, y in enumerate(SLOSH_PROBE_HEIGHTS))
    path = tmp_path / "free.toml"
    path.write_text(FREE_SLOSHING.replace("END", str(end_time)).replace("PROBES", probes))
    return load_case(path)


def dam_break_front(run_path: Path, t: float) -> float:
    """The foremost fluid particle's x at snapshot time ``t`` of an MPS run."""
    mesh = meshio.read(run_path / "snapshots" / f"field_t{t:.4f}.vtu")
    fluid = mesh.point_data["type"] == 0
    return float(mesh.points[fluid, 0].max())
