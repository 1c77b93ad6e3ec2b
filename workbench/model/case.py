"""The Case model: one TOML file describes one physical sloshing case for every solver.

A case file is checked strictly (through :mod:`workbench.model.toml_tables`, the checker experiment
sources use too): an unknown key, a missing key, a wrong type, a non-physical value, a count beyond
the limits below (probe samples, snapshots, table rows) or a table path that leaves the case file's
folder is refused with an :class:`~workbench.errors.InputError` that names the file, the key and what
is allowed. Nothing here knows about any solver; solvers read a :class:`Case` and nothing else.

Conventions (docs/architecture.md): SI units; tank frame with the origin at the inner bottom-left corner,
x along the tank, y up; probes sit on a wall and move with the tank.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.model.toml_tables import (NAME_RULE, TomlTable, ceil_significant, floor_significant, is_name,
                                         read_toml, shown)
from workbench.model.paths import file_kind, resolve_inside
from workbench.model.tables import read_numeric_csv

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "cases"
WALLS = ("left", "right", "bottom", "top")
MOTION_TYPES = ("none", "sway", "roll", "table")
#: a probe counts as "on a wall" when it is this close to it (m)
WALL_TOLERANCE = 1e-6

# Limits of a case, refused when it is loaded (README, "Case files"): what the machine holds (2 cores,
# 24 GiB) and what a sloshing run needs. A probe sample is one row of the run's probe table (float64
# in memory, ~12 characters per value in probes.csv).
#: probe sample intervals, end_time / probe_interval: 250 s at 20 kHz, 83 minutes at 1 kHz
MAX_PROBE_SAMPLES = 5_000_000
#: probe samples x probes: 160 MB of float64 in the run's sampler, ~240 MB of probes.csv
MAX_PROBE_VALUES = 20_000_000
#: snapshots (each writes a surface and, for grid solvers, a grid file)
MAX_SNAPSHOTS = 1000
MAX_PROBES = 64
MAX_WATER_BOXES = 64
#: tank length and height (m): a 1 mm cell to a 1 km tank
TANK_SIZE_RANGE = (1e-3, 1e3)
MAX_GRAVITY = 1e3  # m/s2 (a 100 g centrifuge)
MAX_DENSITY = 1e5  # kg/m3
MAX_VISCOSITY = 10.0  # m2/s
#: harmonic motion periods (s)
PERIOD_RANGE = (1e-3, 1e6)
#: sway amplitudes and table displacements, in tank lengths (sizes)
MAX_SWAY_TANK_LENGTHS = 10
#: roll angles (deg), harmonic or tabulated
MAX_ROLL_DEG = 90.0


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tank:
    length: float
    height: float


@dataclass(frozen=True)
class Fluid:
    density: float
    kinematic_viscosity: float


@dataclass(frozen=True)
class WaterBox:
    x: tuple[float, float]
    y: tuple[float, float]

    @property
    def area(self) -> float:
        return (self.x[1] - self.x[0]) * (self.y[1] - self.y[0])


@dataclass(frozen=True)
class Water:
    """Initial water: a full-width layer of ``depth`` or a list of rectangles (``boxes``)."""

    depth: float | None
    boxes: tuple[WaterBox, ...]

    @property
    def area(self) -> float:
        return sum(b.area for b in self.boxes)

    def contains(self, x, y) -> np.ndarray:
        """True where the tank-frame points (x, y) are initially water (closed boxes)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
        for b in self.boxes:
            inside |= (x >= b.x[0]) & (x <= b.x[1]) & (y >= b.y[0]) & (y <= b.y[1])
        return inside

    def signed_distance(self, x, y) -> np.ndarray:
        """Signed distance to the initial water boundary, positive in water.

        Exact for a single box; for several (non-overlapping) boxes the max over boxes, which is
        exact outside and a close under-estimate where boxes touch.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        best = np.full(np.broadcast(x, y).shape, -np.inf)
        for b in self.boxes:
            cx, cy = 0.5 * (b.x[0] + b.x[1]), 0.5 * (b.y[0] + b.y[1])
            hx, hy = 0.5 * (b.x[1] - b.x[0]), 0.5 * (b.y[1] - b.y[0])
            qx, qy = np.abs(x - cx) - hx, np.abs(y - cy) - hy
            outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
            inside = np.minimum(np.maximum(qx, qy), 0.0)
            best = np.maximum(best, -(outside + inside))
        return best

    @property
    def still_level(self) -> float | None:
        """Height of the still free surface for a layer; None for boxes (no single level)."""
        return self.depth


@dataclass(frozen=True)
class MotionSpec:
    """What the case file says about the motion; :mod:`workbench.motion` turns it into kinematics."""

    type: str
    amplitude: float | None = None  # sway: m; roll (harmonic): deg
    period: float | None = None
    pivot: tuple[float, float] | None = None
    table: Path | None = None
    #: table columns as read: t (s), x (m), y (m), theta (rad) -- roll tables have x = y = 0
    table_data: np.ndarray | None = field(default=None, compare=False, repr=False)
    knot_spacing: float | None = None
    note: str = ""

    @property
    def end_of_table(self) -> float | None:
        return None if self.table_data is None else float(self.table_data[-1, 0])


@dataclass(frozen=True)
class Probe:
    name: str
    x: float
    y: float
    wall: str
    assumed: bool = False
    note: str = ""


@dataclass(frozen=True)
class RunSpec:
    end_time: float
    probe_interval: float
    snapshot_times: tuple[float, ...] = ()

    @property
    def sample_count(self) -> int:
        """How many probe samples a run has (0, dt, 2 dt, ... <= end_time), without building them."""
        return sample_count(self.end_time, self.probe_interval)

    @property
    def sample_times(self) -> np.ndarray:
        """The probe sample times 0, dt, 2 dt, ... <= end_time (as probes.csv holds them)."""
        return np.arange(self.sample_count) * self.probe_interval


@dataclass(frozen=True)
class ExperimentRef:
    """Where the measured curves for this case live (None = no experiment available)."""

    source: Path | None
    note: str = ""


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    gravity: float
    tank: Tank
    fluid: Fluid
    water: Water
    motion: MotionSpec
    probes: tuple[Probe, ...]
    run: RunSpec
    experiment: ExperimentRef
    path: Path | None = None

    @property
    def probe_names(self) -> list[str]:
        return [p.name for p in self.probes]

    def with_end_time(self, end_time: float) -> "Case":
        """The same case run to another end time (checked like the file's value)."""
        _check_end_time(self, end_time, self.path, "run.end_time (--end-time)")
        snaps = tuple(t for t in self.run.snapshot_times if t <= end_time + 1e-12)
        return replace(self, run=replace(self.run, end_time=float(end_time), snapshot_times=snaps))

    def with_motion(self, motion: MotionSpec) -> "Case":
        return replace(self, motion=motion)

    def fingerprint(self) -> dict[str, Any]:
        """Everything that changes the physics or the sampling, as plain JSON-able values.

        The description, notes and experiment are left out: they do not change a run. Table
        motions enter through a hash of the table values, so editing the table changes the key.
        """
        m = self.motion
        motion = {
            "type": m.type,
            "amplitude": m.amplitude,
            "period": m.period,
            "pivot": list(m.pivot) if m.pivot else None,
            "knot_spacing": m.knot_spacing,
            "table_sha256": None
            if m.table_data is None
            else hashlib.sha256(np.ascontiguousarray(m.table_data).tobytes()).hexdigest(),
        }
        return {
            "name": self.name,
            "gravity": self.gravity,
            "tank": [self.tank.length, self.tank.height],
            "fluid": [self.fluid.density, self.fluid.kinematic_viscosity],
            "water": [[list(b.x), list(b.y)] for b in self.water.boxes],
            "motion": motion,
            "probes": [[p.name, p.x, p.y] for p in self.probes],
            "run": [self.run.end_time, self.run.probe_interval, list(self.run.snapshot_times)],
        }

    def content_hash(self) -> str:
        text = json.dumps(self.fingerprint(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# loading and validation
# --------------------------------------------------------------------------------------------


def builtin_case_names() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def resolve_case_path(name_or_path: str | Path) -> Path:
    """A built-in case name or the path of a case file."""
    text = str(name_or_path)
    if "\x00" in text:
        raise InputError(None, "case", "the case name holds a NUL character", "a built-in case name or a path")
    p = Path(text).expanduser()
    if p.suffix == ".toml" or file_kind(p) is not None or "/" in text:
        if file_kind(p) != "file":
            raise InputError(p, None, "case file not found", "a built-in case name "
                             f"({', '.join(builtin_case_names())}) or the path of a .toml case file")
        return p
    builtin = BUILTIN_DIR / f"{text}.toml"
    if is_name(text) and builtin.is_file():
        return builtin
    raise InputError(None, "case", f"unknown case {shown(text)}",
                     f"{', '.join(builtin_case_names())} or the path of a .toml case file")


def load_case(name_or_path: str | Path) -> Case:
    """Load and validate a case by built-in name or file path."""
    path = resolve_case_path(name_or_path)
    return case_from_dict(read_toml(path, "a case file"), path)


def case_from_dict(raw: dict, path: Path | None = None) -> Case:
    """Build and validate a Case from parsed TOML (``path`` is used in messages and for tables)."""
    top = TomlTable(raw, path)
    top.allow("name", "description", "gravity", "tank", "fluid", "water", "motion", "probes", "run", "experiment")
    name = top.text("name")
    if not is_name(name):
        raise top.error("name", f"{shown(name)} is not a usable case name", NAME_RULE)
    description = top.text("description", "")
    gravity = top.number("gravity", 9.81, above=0.0, maximum=MAX_GRAVITY,
                         allowed=f"an acceleration in m/s2, 0 < gravity <= {MAX_GRAVITY:g}")

    for section in ("tank", "fluid", "water", "motion", "run"):
        if not top.has(section):
            raise InputError(path, section, "missing section", f"[{section}]")

    t = top.table("tank").allow("length", "height")
    lo, hi = TANK_SIZE_RANGE
    size = f"a length in m, {lo:g} <= value <= {hi:g}"
    tank = Tank(t.number("length", minimum=lo, maximum=hi, allowed=size),
                t.number("height", minimum=lo, maximum=hi, allowed=size))

    f = top.table("fluid").allow("density", "kinematic_viscosity")
    fluid = Fluid(f.number("density", above=0.0, maximum=MAX_DENSITY,
                           allowed=f"kg/m3, 0 < density <= {MAX_DENSITY:g}"),
                  f.number("kinematic_viscosity", minimum=0.0, maximum=MAX_VISCOSITY,
                           allowed=f"m2/s, 0 <= kinematic_viscosity <= {MAX_VISCOSITY:g}"))

    water = _water(top.table("water"), tank)
    run = _run(top.table("run"))
    motion = _motion(top.table("motion"), tank, gravity, path)
    probes = _probes(top, tank)
    experiment = _experiment(top.table("experiment", required=False), path)
    top.finish()

    case = Case(name=name, description=description, gravity=gravity, tank=tank, fluid=fluid, water=water,
                motion=motion, probes=probes, run=run, experiment=experiment, path=path)
    _check_end_time(case, run.end_time, path, "run.end_time", sampling_key="run.probe_interval")
    return case


def _water(w: TomlTable, tank: Tank) -> Water:
    w.allow("depth", "box")
    if w.has("depth") and w.has("box"):
        raise w.error("depth", "give either depth or [[water.box]], not both")
    if w.has("depth"):
        depth = w.number("depth", above=0.0, allowed=f"0 < depth < {tank.height:g}")
        if depth >= tank.height:
            raise w.error("depth", f"water depth {depth:g} m reaches the tank ceiling ({tank.height:g} m)",
                          f"0 < depth < {tank.height:g}")
        w.finish()
        return Water(depth=depth, boxes=(WaterBox((0.0, tank.length), (0.0, depth)),))
    if not w.has("box"):
        raise w.error("depth", "missing", "depth = <m> or one or more [[water.box]] with x = [x0, x1], y = [y0, y1]")
    boxes: list[WaterBox] = []
    for b in w.tables("box", max_items=MAX_WATER_BOXES, allowed="[[water.box]] tables with x = [x0, x1], y = [y0, y1]"):
        b.allow("x", "y")
        x, y = b.pair("x"), b.pair("y")
        for key, (lo, hi), top in (("x", x, tank.length), ("y", y, tank.height)):
            if not (0.0 <= lo < hi <= top):
                raise b.error(key, f"{[lo, hi]} is not inside the tank", f"0 <= {key}0 < {key}1 <= {top:g}")
        if y[1] >= tank.height:
            raise b.error("y", f"water reaches the tank ceiling ({tank.height:g} m)", f"y1 < {tank.height:g}")
        for j, other in enumerate(boxes):
            if min(x[1], other.x[1]) > max(x[0], other.x[0]) and min(y[1], other.y[1]) > max(y[0], other.y[0]):
                raise b.error("x", f"overlaps water.box[{j}]", "non-overlapping rectangles")
        b.finish()
        boxes.append(WaterBox(x, y))
    w.finish()
    return Water(depth=None, boxes=tuple(boxes))


def _run(r: TomlTable) -> RunSpec:
    r.allow("end_time", "probe_interval", "snapshot_times")
    end = r.number("end_time", above=0.0, allowed="a positive time in s")
    dt = r.number("probe_interval", above=0.0, allowed="a positive time in s")
    if dt > end:
        raise r.error("probe_interval", f"{dt:g} s is longer than end_time {end:g} s", f"0 < probe_interval <= {end:g}")
    snaps = r.numbers("snapshot_times")
    for s in snaps:
        if not 0.0 <= s <= end:
            raise r.error("snapshot_times", f"{s:g} s is outside the run", f"times in [0, {end:g}]")
    unique = tuple(sorted(set(snaps)))
    if len(unique) > MAX_SNAPSHOTS:
        raise r.error("snapshot_times", f"{len(unique):,} snapshot times", f"at most {MAX_SNAPSHOTS:,}")
    r.finish()
    return RunSpec(end, dt, unique)


def _motion(m: TomlTable, tank: Tank, gravity: float, path: Path | None) -> MotionSpec:
    kind = m.text("type", choices=MOTION_TYPES)
    note = m.text("note", "")
    lo, hi = PERIOD_RANGE
    period_rule = f"a period in s, {lo:g} <= period <= {hi:g}"
    if kind == "none":
        m.allow("type", "note")
        spec = MotionSpec("none", note=note)
    elif kind == "sway":
        m.allow("type", "amplitude", "period", "note")
        reach = MAX_SWAY_TANK_LENGTHS * tank.length
        amp = m.number("amplitude", minimum=-reach, maximum=reach,
                       allowed=f"the sway amplitude in m, |amplitude| <= {reach:g} ({MAX_SWAY_TANK_LENGTHS} tank lengths)")
        period = m.number("period", minimum=lo, maximum=hi, allowed=period_rule)
        spec = MotionSpec("sway", amplitude=amp, period=period, note=note)
    elif kind == "roll":
        m.allow("type", "pivot", "table", "knot_spacing", "amplitude", "period", "note")
        pivot = m.pair("pivot")
        _check_pivot(m, pivot, tank)
        if m.has("table"):
            for k in ("amplitude", "period"):
                if m.has(k):
                    raise m.error(k, "give either table or amplitude + period for a roll, not both")
            file, data = _read_table(m, path, ("t_s", "roll_deg"), tank)
            table = np.column_stack([data[:, 0], np.zeros(len(data)), np.zeros(len(data)), np.radians(data[:, 1])])
            knots = _knot_spacing(m, data)
            spec = MotionSpec("roll", pivot=pivot, table=file, table_data=table, knot_spacing=knots, note=note)
        else:
            if not m.has("amplitude"):
                raise m.error("table", "missing",
                              'table = "file.csv" (t_s, roll_deg) or amplitude = <deg> with period = <s>')
            if m.has("knot_spacing"):
                raise m.error("knot_spacing", "only applies to a roll table")
            amp = m.number("amplitude", above=-MAX_ROLL_DEG, below=MAX_ROLL_DEG,
                           allowed=f"the roll amplitude in degrees, |amplitude| < {MAX_ROLL_DEG:g}")
            period = m.number("period", minimum=lo, maximum=hi, allowed=period_rule)
            spec = MotionSpec("roll", amplitude=amp, period=period, pivot=pivot, note=note)
    else:  # table
        m.allow("type", "table", "pivot", "knot_spacing", "note")
        pivot = m.pair("pivot", required=False) or (0.0, 0.0)
        _check_pivot(m, pivot, tank)
        file, data = _read_table(m, path, ("t_s", "x_m", "y_m", "theta_deg"), tank)
        table = np.column_stack([data[:, 0], data[:, 1], data[:, 2], np.radians(data[:, 3])])
        knots = _knot_spacing(m, data)
        spec = MotionSpec("table", pivot=pivot, table=file, table_data=table, knot_spacing=knots, note=note)
    m.finish()
    if spec.table_data is not None:
        _check_table_spline(m, spec, tank, gravity)
    return spec


def _check_pivot(m: TomlTable, pivot, tank: Tank) -> None:
    span = 10 * max(tank.length, tank.height)
    if not all(abs(c) <= span for c in pivot):
        raise m.error("pivot", f"{list(pivot)} is implausibly far from the tank", f"within {span:g} m of the tank")


def _read_table(m: TomlTable, case_path: Path | None, columns: tuple[str, ...], tank: Tank) -> tuple[Path, np.ndarray]:
    """A motion table CSV inside the case file's folder: '#' comments, a header naming ``columns``,
    then numbers; at least 4 rows (a cubic spline), strictly increasing t_s from t <= 0."""
    allowed = f"a CSV file with columns {', '.join(columns)}"
    name = m.text("table", allowed=allowed)
    base = case_path.parent if case_path is not None else Path.cwd()
    key = m.key("table")
    file = resolve_inside(name, base, m.source, key, f"{allowed}, inside the case file's folder")
    tab = read_numeric_csv(file, columns, source=m.source, key=key, min_rows=4, increasing="t_s", allowed=allowed)
    data = np.column_stack([tab.columns[c] for c in columns])
    if data[0, 0] > 0:
        raise m.error("table", f"{file}: starts at t = {data[0, 0]:g} s", "a table that starts at t <= 0")
    angles = tab.columns[columns[-1]]
    worst = int(np.argmax(np.abs(angles)))
    if abs(angles[worst]) >= MAX_ROLL_DEG:
        raise m.error("table", f"{file}: line {tab.lines[worst]}: {columns[-1]} = {angles[worst]:g} deg",
                      f"|{columns[-1]}| < {MAX_ROLL_DEG:g} deg")
    reach = MAX_SWAY_TANK_LENGTHS * max(tank.length, tank.height)
    for c in columns[1:-1]:
        worst = int(np.argmax(np.abs(tab.columns[c])))
        if abs(tab.columns[c][worst]) > reach:
            raise m.error("table", f"{file}: line {tab.lines[worst]}: {c} = {tab.columns[c][worst]:g} m",
                          f"|{c}| <= {reach:g} m ({MAX_SWAY_TANK_LENGTHS} tank sizes)")
    return file, data


def _knot_spacing(m: TomlTable, data: np.ndarray) -> float | None:
    """knot_spacing of a least-squares table spline: at most rows - 4 inner knots."""
    knots = m.number("knot_spacing", required=False, above=0.0, allowed="a positive spacing in s")
    if knots is None:
        return None
    span = float(data[-1, 0] - data[0, 0])
    inner = span / knots  # inner knots: floor(inner) as workbench.model.motion places them
    room = len(data) - 4  # a cubic least-squares spline has inner knots + 4 coefficients
    if math.floor(inner - 1e-9) > room:
        finest = ceil_significant(span / (room + 1))
        raise m.error("knot_spacing", f"{knots:g} s puts about {inner:.3g} knots in the table's {span:g} s, "
                      f"more than its {len(data)} rows can fit", f"knot_spacing >= {finest:.3g} s")
    # the knots as workbench.model.motion places them: every interval needs a row of the table, or
    # the least-squares fit is left free there (Schoenberg-Whitney)
    t0, t1 = float(data[0, 0]), float(data[-1, 0])
    inside = t0 + knots * np.arange(1, int(np.floor(inner - 1e-9)) + 1)
    edges = np.r_[t0, inside[inside < t1 - 1e-12], t1]
    rows_in = np.histogram(data[:, 0], edges)[0]
    if np.any(rows_in == 0):
        i = int(np.argmax(rows_in == 0))
        raise m.error("knot_spacing", f"the knot interval {edges[i]:g} .. {edges[i + 1]:g} s holds no row of the "
                      "table, so no cubic spline fits it there", "a larger knot_spacing, or none (interpolate every row)")
    return knots


def _check_table_spline(m: TomlTable, spec: MotionSpec, tank: Tank, gravity: float) -> None:
    """The table's spline can be built (the least-squares fit needs rows in every knot interval)."""
    from workbench.model.table_spline import TableSpline

    if spec.table_data is None:
        return
    try:
        for column in (1, 2, 3):
            TableSpline(spec.table_data[:, 0], spec.table_data[:, column], spec.knot_spacing)
    except (ValueError, np.linalg.LinAlgError):
        key = "knot_spacing" if spec.knot_spacing is not None else "table"
        raise m.error(key, "no cubic spline fits the table with these knots (every knot interval needs rows "
                      "of the table)", "a larger knot_spacing, or none (interpolate every row)") from None


def _check_end_time(case: Case, end_time: float, path: Path | None, key: str, *,
                    sampling_key: str | None = None) -> None:
    if isinstance(end_time, bool) or not isinstance(end_time, (int, float)) or not (
            math.isfinite(end_time) and end_time > 0):
        raise InputError(path, key, f"must be a positive finite time, got {shown(end_time)}")
    table_end = case.motion.end_of_table
    if table_end is not None and end_time > table_end + 1e-9:
        raise InputError(path, key, f"{end_time:g} s runs past the end of the motion table ({table_end:g} s)",
                         f"end_time <= {table_end:g}")
    dt = case.run.probe_interval
    if dt > end_time:
        raise InputError(path, key, f"{end_time:g} s is shorter than probe_interval {dt:g} s")
    _check_sampling(path, sampling_key or key, end_time, dt, len(case.probes))


def sample_count(end_time: float, probe_interval: float) -> int:
    """Probe sample times 0, dt, 2 dt, ... <= end_time (as probes.csv holds them), without building them."""
    ratio = end_time / probe_interval
    return int(math.floor(ratio + 1e-9)) + 1 if ratio < 1e18 else 10**18


def _check_sampling(path: Path | None, key: str, end: float, dt: float, n_probes: int) -> None:
    """Refuse a run whose probe table would not fit: MAX_PROBE_SAMPLES, MAX_PROBE_VALUES."""
    count = sample_count(end, dt)
    shown_count = f"{count:,}" if count < 10**15 else f"{end / dt:.3g}"
    if count > MAX_PROBE_SAMPLES + 1:
        raise InputError(path, key, f"end_time {end:g} s at probe_interval {dt:g} s means {shown_count} probe samples",
                         f"end_time / probe_interval <= {MAX_PROBE_SAMPLES:,}: probe_interval >= "
                         f"{ceil_significant(end / MAX_PROBE_SAMPLES, 4):.4g} s for this end_time, or "
                         f"end_time <= {floor_significant(dt * MAX_PROBE_SAMPLES, 4):.4g} s at this interval")
    values = count * n_probes
    if values > MAX_PROBE_VALUES:
        most = MAX_PROBE_VALUES // n_probes  # samples
        raise InputError(path, key, f"{count:,} probe samples x {n_probes} probes = {values:,} values",
                         f"at most {MAX_PROBE_VALUES:,} values (samples x probes): probe_interval >= "
                         f"{ceil_significant(end / (most - 1), 4):.4g} s for this end_time, or fewer probes")


def _probes(top: TomlTable, tank: Tank) -> tuple[Probe, ...]:
    probes: list[Probe] = []
    names: set[str] = set()
    for p in top.tables("probes", max_items=MAX_PROBES, allowed="one or more [[probes]] with name, x, y"):
        p.allow("name", "x", "y", "assumed", "note")
        name = p.text("name")
        if not is_name(name) or name == "t":
            raise p.error("name", f"{shown(name)} cannot be a column name", f"{NAME_RULE}; not 't'")
        if name in names:
            raise p.error("name", f"duplicate probe name {name!r}", "unique names")
        x, y = p.number("x"), p.number("y")
        wall = probe_wall(x, y, tank)
        if wall is None:
            raise p.error("x", f"probe {name} at ({x:g}, {y:g}) m is not on a wall",
                          f"x = 0 or x = {tank.length:g} with 0 <= y <= {tank.height:g}, "
                          f"or y = 0 or y = {tank.height:g} with 0 <= x <= {tank.length:g}")
        probes.append(Probe(name, x, y, wall, p.boolean("assumed", False), p.text("note", "")))
        p.finish()
        names.add(name)
    return tuple(probes)


def probe_wall(x: float, y: float, tank: Tank) -> str | None:
    """Which wall the point lies on (left/right before bottom/top at corners), or None."""
    tol = WALL_TOLERANCE
    in_y = -tol <= y <= tank.height + tol
    in_x = -tol <= x <= tank.length + tol
    if in_y and abs(x) <= tol:
        return "left"
    if in_y and abs(x - tank.length) <= tol:
        return "right"
    if in_x and abs(y) <= tol:
        return "bottom"
    if in_x and abs(y - tank.height) <= tol:
        return "top"
    return None


def wall_normal(wall: str) -> tuple[float, float]:
    """Unit normal pointing from the wall into the tank."""
    return {"left": (1.0, 0.0), "right": (-1.0, 0.0), "bottom": (0.0, 1.0), "top": (0.0, -1.0)}[wall]



def _experiment(e: TomlTable | None, path: Path | None) -> ExperimentRef:
    """[experiment] source: a folder inside the case file's folder (or a --data-dir folder)."""
    if e is None:
        return ExperimentRef(None, "")
    e.allow("source", "note")
    note = e.text("note", "")
    src = e.text("source", required=False)
    e.finish()
    if not src:
        return ExperimentRef(None, note)
    base = path.parent if path is not None else Path.cwd()
    allowed = "a folder (relative to the case file) holding source.toml and the curve CSVs"
    folder = resolve_inside(src, base, path, "experiment.source", allowed)
    if file_kind(folder) != "folder":
        raise e.error("source", f"experiment folder {str(folder)!r} does not exist", allowed)
    return ExperimentRef(folder, note)
