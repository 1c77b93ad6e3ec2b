"""The contract between the workbench and an outside program (docs/outside-solvers.md).

In: one JSON file, ``input.json``, written into the run's staging folder by :func:`write_input`:
the resolved case, the settings, the tank motion sampled at a stated rate (lab pose, velocities,
accelerations, and the tank-frame body force of :mod:`workbench.model.motion` as its four
time series plus the formula), the probe positions, the end time, the probe sample times and the
snapshot times with the file names expected for them.

Out: the program writes into its output folder

- ``probes.csv``: column ``t`` (s, increasing, from 0 to at least the last sample time) then one
  column per probe, named as in the case, gauge pressure in Pa; checked by :func:`read_probes`
  and resampled (linearly) onto the case's sample times;
- optionally ``centre_of_mass.csv`` (columns ``t, x_m, y_m``: the water's centre of mass in the
  tank frame; the free-sloshing check fits its period to it where it is given);
- optionally ``snapshots/surface_t{t:.4f}.csv`` (columns ``t, polyline, x, y``, tank frame), the
  field snapshots ``snapshots/field_t{t:.4f}.vtu`` (the contract of :mod:`workbench.rundir.snapshots`:
  pressure, velocity, water_fraction; the report draws them) and any further VTU files, copied into
  the run's ``snapshots/``;

and reports progress with stdout lines ``@progress t=<simulated s> [free text]`` and, at the end,
optionally ``@result steps=<int> [<count name>=<int> ...]`` (:func:`parse_progress_line`).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from workbench import __version__
from workbench.files import atomic_write_json
from workbench.model.case import Case
from workbench.model.motion import TankMotion
from workbench.rundir.snapshots import field_path, surface_stem

INPUT_FORMAT = "workbench-outside-input"
INPUT_FORMAT_VERSION = 1
INPUT_FILE = "input.json"
PROBES_FILE = "probes.csv"
SNAPSHOT_FOLDER = "snapshots"
SURFACE_COLUMNS = ("t", "polyline", "x", "y")
CENTRE_OF_MASS_FILE = "centre_of_mass.csv"
CENTRE_OF_MASS_COLUMNS = ("t", "x_m", "y_m")
BODY_FORCE_FORMULA = (
    "f(r, v, t) = (fx0, fy0) + alpha * (sy, -sx) + omega^2 * (sx, sy) + 2 * omega * (vy, -vx), "
    "s = r - pivot, r the tank-frame position, v the tank-frame (relative) velocity: gravity and the "
    "pivot's acceleration, Euler, centrifugal and Coriolis terms, per unit mass, tank-frame components")
PROGRESS_PREFIX = "@progress"
RESULT_PREFIX = "@result"
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_PROGRESS = re.compile(rf"@progress\s+t\s*=\s*({_NUMBER})(?:\s+(.*))?\s*\Z")
_RESULT_ITEM = re.compile(r"([A-Za-z][A-Za-z0-9_]{0,63})=(\d{1,18})\Z")


class OutputProblem(Exception):
    """What is wrong with a file the program wrote (the message names the file)."""


def motion_samples(case: Case, rate_hz: float) -> dict[str, Any]:
    """The tank motion from t = 0 to the end time at ``rate_hz`` (the last sample at or after the end)."""
    motion = TankMotion.from_case(case)
    n = int(math.ceil(case.run.end_time * rate_hz - 1e-9)) + 1
    t = np.arange(n) / rate_hz
    k = motion.kinematics(t)
    uniform = motion.uniform_body_force(t)
    return {
        "sample_rate_hz": rate_hz,
        "count": n,
        "t": t.tolist(),
        "pivot": motion.pivot.tolist(),
        "describe": motion.describe(),
        "rotates": bool(motion.rotates),
        "lab_pose": {"what": "pivot displacement x, y (m) in the lab from its rest position, roll angle theta (rad, "
                             "counter-clockwise); a tank point r is at X = pivot + d + R(theta) (r - pivot)",
                     "x": k.displacement[:, 0].tolist(), "y": k.displacement[:, 1].tolist(),
                     "theta": k.angle.tolist()},
        "lab_velocity": {"x": k.velocity[:, 0].tolist(), "y": k.velocity[:, 1].tolist(),
                         "theta": k.angular_velocity.tolist()},
        "lab_acceleration": {"x": k.acceleration[:, 0].tolist(), "y": k.acceleration[:, 1].tolist(),
                             "theta": k.angular_acceleration.tolist()},
        "body_force": {"formula": BODY_FORCE_FORMULA,
                       "fx0": uniform[:, 0].tolist(), "fy0": uniform[:, 1].tolist(),
                       "omega": k.angular_velocity.tolist(), "alpha": k.angular_acceleration.tolist()},
    }


def body_force_examples(case: Case) -> list[dict[str, Any]]:
    """A few values of the full body force, for a program to check its reading of the formula."""
    motion = TankMotion.from_case(case)
    L, H = case.tank.length, case.tank.height
    out = []
    for frac in (0.25, 0.5, 0.75):
        t = round(frac * case.run.end_time, 6)
        for point, velocity in (((0.0, 0.0), (0.0, 0.0)), ((L, 0.5 * H), (0.3, -0.2))):
            f = motion.body_force(np.array(point), t, np.array(velocity))
            out.append({"t": t, "point": list(point), "velocity": list(velocity), "force": [float(f[0]), float(f[1])]})
    return out


def input_document(case: Case, solver_name: str, solver_version: str, settings: dict[str, Any], rate_hz: float,
                   output: Path) -> dict[str, Any]:
    water = case.water
    run = case.run
    sample_times = run.sample_times
    return {
        "format": INPUT_FORMAT,
        "format_version": INPUT_FORMAT_VERSION,
        "workbench_version": __version__,
        "units": "SI: m, s, kg, Pa (gauge: 0 = the ullage/air pressure), rad",
        "frame": "tank frame: origin at the inner bottom-left corner, x along the tank, y up; probes move with the tank",
        "solver": {"name": solver_name, "version": solver_version},
        "settings": settings,
        "case": {
            "name": case.name, "description": case.description, "gravity": case.gravity,
            "tank": {"length": case.tank.length, "height": case.tank.height},
            "fluid": {"density": case.fluid.density, "kinematic_viscosity": case.fluid.kinematic_viscosity},
            "water": {"depth": water.depth,
                      "boxes": [{"x": list(b.x), "y": list(b.y)} for b in water.boxes],
                      "area": water.area},
            "motion": {"type": case.motion.type, "amplitude": case.motion.amplitude, "period": case.motion.period,
                       "pivot": list(case.motion.pivot) if case.motion.pivot is not None else None,
                       "amplitude_unit": "deg" if case.motion.type == "roll" else "m"},
        },
        "probes": [{"name": p.name, "x": p.x, "y": p.y, "wall": p.wall} for p in case.probes],
        "end_time": run.end_time,
        "probe_interval": run.probe_interval,
        "sample_count": int(len(sample_times)),
        "last_sample_time": float(sample_times[-1]),
        "snapshot_times": list(run.snapshot_times),
        "motion": motion_samples(case, rate_hz),
        "body_force_examples": body_force_examples(case),
        "output": {
            "folder": str(output),
            "probes_csv": PROBES_FILE,
            "probes_columns": ["t"] + case.probe_names,
            "snapshot_surface_files": [f"{SNAPSHOT_FOLDER}/{surface_stem(t)}.csv" for t in run.snapshot_times],
            "surface_columns": list(SURFACE_COLUMNS),
            "snapshot_field_files": [f"{SNAPSHOT_FOLDER}/{field_path(Path(), t).name}" for t in run.snapshot_times],
            "field_arrays": {"pressure": "Pa, gauge", "velocity": "m/s, relative to the tank",
                             "water_fraction": "1 = water, 0 = air, fractional allowed",
                             "boundary": "optional, particles: 1 = wall particle"},
            "field_layout": "VTU, tank frame, z = 0: particles as vertex cells with point data, or grid cells "
                            "(quad, or hexahedron one cell deep) with cell data",
            "centre_of_mass_csv": CENTRE_OF_MASS_FILE,
            "centre_of_mass_columns": list(CENTRE_OF_MASS_COLUMNS),
            "progress_line": "@progress t=<simulated time in s> [free text]",
            "result_line": "@result steps=<int> [<count name>=<int> ...]",
        },
    }


def write_input(path: Path, document: dict[str, Any]) -> None:
    atomic_write_json(path, document)


# --------------------------------------------------------------------------------------------
# reading what the program wrote
# --------------------------------------------------------------------------------------------


def read_probes(file: Path, case: Case, shown_as: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, values[n, probes]) of a probes.csv, in the case's probe order, or an
    :class:`OutputProblem` naming ``shown_as`` and the first thing wrong (one line)."""
    t, values, problems = check_probes(file, case, shown_as)
    if problems:
        raise OutputProblem(problems[0])
    return t, values


def check_probes(file: Path, case: Case, shown_as: str) -> tuple[np.ndarray | None, np.ndarray | None, list[str]]:
    """(t, values, problems): every problem of a probes.csv against the case, one line each (the
    columns against the case's probes, the numbers, the time range against the case's)."""
    names = case.probe_names
    expected = ["t"] + names
    if not file.is_file():
        return None, None, [f"{shown_as}: not written (expected columns {', '.join(expected)})"]
    try:
        df = pd.read_csv(file, dtype=str, keep_default_na=False, comment="#", skipinitialspace=True)
    except pd.errors.EmptyDataError:
        return None, None, [f"{shown_as}: empty (expected a header {','.join(expected)} and one row per time)"]
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
        first = str(err).strip().splitlines()[-1] if str(err).strip() else type(err).__name__
        return None, None, [f"{shown_as}: not a CSV table ({first[:120]})"]
    problems = []
    columns = [str(c).strip() for c in df.columns]
    df.columns = columns
    if columns != expected:
        missing = [c for c in expected if c not in columns]
        extra = [c for c in columns if c not in expected]
        if not missing and not extra:
            why = "in another order"
        else:
            why = "; ".join(part for part in (f"missing {', '.join(missing)}" if missing else "",
                                              f"unexpected {', '.join(_short(c) for c in extra[:6])}" if extra else "")
                            if part)
        problems.append(f"{shown_as}: columns do not match the case's probes: {why} (expected {', '.join(expected)})")
    if len(df) < 2:
        return None, None, problems + [f"{shown_as}: {len(df)} row(s); a record needs at least 2 (t = 0 to the "
                                       "end time)"]
    present = [c for c in expected if c in columns]
    values = np.full((len(df), len(expected)), np.nan)
    for j, col in enumerate(expected):
        if col not in present:
            continue
        numbers = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(numbers)
        if bad.any():
            row = int(np.argmax(bad))
            what = "not a number" if df[col].iloc[row].strip().lower() not in ("nan", "inf", "-inf", "+inf") else "not finite"
            problems.append(f"{shown_as}: column {col}, data row {row + 1}: {what}")
        values[:, j] = numbers
    if "t" not in present or not np.isfinite(values[:, 0]).all():
        return None, None, problems
    t = values[:, 0]
    steps = np.diff(t)
    if (steps <= 0).any():
        row = int(np.argmax(steps <= 0)) + 2
        problems.append(f"{shown_as}: column t does not increase at data row {row} (t = {t[row - 1]:.6g} s after "
                        f"{t[row - 2]:.6g} s)")
    first, last = float(case.run.sample_times[0]), float(case.run.sample_times[-1])
    tol = 1e-6 * max(1.0, last) + 1e-9
    if t[0] > first + tol:
        problems.append(f"{shown_as}: starts at t = {t[0]:.6g} s, after the case's first sample time {first:g} s "
                        "(a record starts at t = 0)")
    if t[-1] < last - tol:
        problems.append(f"{shown_as}: ends at t = {t[-1]:.6g} s, before the case's last sample time {last:g} s "
                        f"(end time {case.run.end_time:g} s): a partial record")
    return t, values[:, 1:], problems


def _short(text: str, limit: int = 24) -> str:
    text = "".join(c if c.isprintable() else "?" for c in text)
    return text if len(text) <= limit else text[:limit] + "..."


def check_surfaces(folder: Path, shown_as: str) -> list[Path]:
    """The program's surface CSVs, each checked for the surface columns; returns the files."""
    files = sorted(folder.glob("surface_t*.csv")) if folder.is_dir() else []
    for f in files:
        try:
            header = pd.read_csv(f, nrows=0).columns
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError):
            raise OutputProblem(f"{shown_as}/{f.name}: not a CSV table (expected columns "
                                f"{', '.join(SURFACE_COLUMNS)})") from None
        if [str(c).strip() for c in header] != list(SURFACE_COLUMNS):
            raise OutputProblem(f"{shown_as}/{f.name}: columns must be {', '.join(SURFACE_COLUMNS)}")
    return files


def read_centre_of_mass(file: Path, shown_as: str) -> pd.DataFrame | None:
    """The program's centre_of_mass.csv (None when it wrote none), checked: its columns, finite numbers,
    increasing t."""
    if not file.is_file():
        return None
    try:
        df = pd.read_csv(file)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError):
        raise OutputProblem(f"{shown_as}: not a CSV table (expected columns {', '.join(CENTRE_OF_MASS_COLUMNS)})") from None
    if [str(c).strip() for c in df.columns] != list(CENTRE_OF_MASS_COLUMNS):
        raise OutputProblem(f"{shown_as}: columns must be {', '.join(CENTRE_OF_MASS_COLUMNS)}")
    values = df.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    if len(values) < 2 or not np.isfinite(values).all() or (np.diff(values[:, 0]) <= 0).any():
        raise OutputProblem(f"{shown_as}: needs at least 2 rows of finite numbers with t increasing")
    return pd.DataFrame(values, columns=list(CENTRE_OF_MASS_COLUMNS))


def parse_progress_line(line: str) -> tuple[str, Any] | None:
    """("progress", (t, info)) or ("result", {key: int}) for a protocol line, None for any other."""
    text = line.strip()
    if text.startswith(PROGRESS_PREFIX):
        m = _PROGRESS.match(text)
        if m is None:
            return None
        t = float(m.group(1))
        return ("progress", (t, (m.group(2) or "")[:80])) if math.isfinite(t) else None
    if text.startswith(RESULT_PREFIX):
        out = {}
        for item in text[len(RESULT_PREFIX):].split():
            m = _RESULT_ITEM.match(item)
            if m:
                out[m.group(1)] = int(m.group(2))
        return "result", out
    return None


def load_input(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text(encoding="utf-8"))
