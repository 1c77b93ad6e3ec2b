"""The solver description file: an outside program described in TOML (docs/outside-solvers.md).

::

    name = "toysph"                      # letters, digits, _ - . (the solver's name everywhere)
    version = "1.0"                      # bump it when the program's numerics change
    description = "..."                  # one line for `workbench doctor` and the report
    command = ["{python}", "{solver_dir}/toysph.py", "{input}", "{output}"]
    time_limit_s = 600                   # wall time before the program is stopped (a failed run)
    motion_sample_rate_hz = 1000         # optional: rate of the motion tables in the JSON input
    element_name = "particles"           # optional: what element_count counts
    element_count = "water_area / resolution^2"   # optional: for the plan's cost estimate
    max_elements = 1000000               # optional: refuse larger runs before anything is written
    requires = ["pysph"]                 # optional: Python modules the program needs
    install = "pip install '.[pysph]'"   # optional: how to get them (doctor and the plan say it)

    [settings]                           # the defaults; each value's type is the setting's type
    resolution = 0.01
    scheme = "wcsph"

    [settings_help]                      # optional: one line per setting
    resolution = "particle spacing (m)"

    [choices]                            # optional: the allowed values of a text setting
    scheme = ["wcsph", "edac"]

    [ranges]                             # optional: [min, max] of a number setting
    resolution = [0.001, 0.1]

    [profiles.quick]                     # optional: the quick profile's changes to the defaults
    resolution = 0.02

    [workbench]                          # optional: its place in the workbench
    plan = true                          # part of `workbench validate`'s plan
    report_order = 200
    colour = "tab:brown"
    line_style = "-"
    reference_rank = 100                 # may stand as the reference of a case without experiment

Everything is checked when the file is read: an unknown key, a wrong type, a placeholder that is
not one of ``{input} {output} {solver_dir} {python}``, an element count that names an unknown
quantity is one :class:`~workbench.errors.InputError` naming the file, the key and what is allowed.
"""

from __future__ import annotations

import ast
import hashlib
import math
import re
import string
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.model.toml_tables import NAME_RULE, TomlTable, is_name, read_toml, shown

PLACEHOLDERS = ("input", "output", "solver_dir", "python")
TOP_KEYS = ("name", "version", "description", "command", "time_limit_s", "motion_sample_rate_hz", "element_name",
            "element_count", "max_elements", "requires", "install", "settings", "settings_help", "choices", "ranges",
            "profiles", "workbench")
WORKBENCH_KEYS = ("plan", "plan_order", "report_order", "colour", "line_style", "reference_rank")
#: the time limit's range (s): a second to a week
TIME_LIMIT_RANGE = (0.1, 7 * 86400.0)
MOTION_RATE_RANGE = (1.0, 100_000.0)
#: the quantities an element count may use besides the numeric settings
COUNT_NAMES = ("water_area", "tank_length", "tank_height", "tank_area", "end_time", "probe_interval")
COUNT_FUNCTIONS = {"sqrt": math.sqrt, "ceil": math.ceil, "floor": math.floor, "min": min, "max": max,
                   "abs": abs}
#: colours given to described solvers that do not choose one (after the in-house ones)
PALETTE = ("tab:brown", "tab:olive", "tab:pink", "darkgoldenrod", "teal", "indigo", "crimson", "slategray")


@dataclass(frozen=True)
class SolverDescription:
    path: Path
    name: str
    version: str
    description: str
    command: tuple[str, ...]
    time_limit_s: float
    motion_sample_rate_hz: float
    settings: dict[str, Any]
    settings_help: dict[str, str]
    profiles: dict[str, dict[str, Any]]
    choices: dict[str, tuple[str, ...]] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    element_name: str = "elements"
    element_count: str | None = None
    max_elements: int | None = None
    requires: tuple[str, ...] = ()
    install: str = ""
    plan_order: int | None = 100
    report_order: int = 200
    reference_rank: int | None = None
    colour: str | None = None
    line_style: str = "-"
    #: sha256 of the file's bytes: part of the solver version, so editing the file is a new run key
    sha256: str = field(default="", compare=False)

    @property
    def folder(self) -> Path:
        return self.path.parent

    def missing_requirements(self) -> list[str]:
        """The ``requires`` modules that cannot be imported here."""
        import importlib.util

        out = []
        for module in self.requires:
            try:
                found = importlib.util.find_spec(module) is not None
            except (ImportError, ValueError):
                found = False
            if not found:
                out.append(module)
        return out

    def count_elements(self, values: dict[str, float]) -> float:
        if self.element_count is None:
            return 0.0
        return _evaluate(ast.parse(self.element_count.replace("^", "**"), mode="eval").body, values)


def _setting_value(table: TomlTable, key: str, v: Any) -> Any:
    if isinstance(v, (bool, int, float, str)):
        if isinstance(v, float) and not math.isfinite(v):
            raise table.error(key, f"must be finite, got {v}")
        return v
    raise table.error(key, f"must be a number, an integer, true/false or a string, got {type(v).__name__}")


def _typed_like(table: TomlTable, key: str, v: Any, default: Any) -> Any:
    """A profile's value must have its default's type (an integer may stand for a number)."""
    v = _setting_value(table, key, v)
    if isinstance(default, bool) != isinstance(v, bool) or (
            isinstance(default, str) != isinstance(v, str)) or (
            isinstance(default, int) and not isinstance(default, bool) and isinstance(v, float)):
        raise table.error(key, f"has type {type(v).__name__}, the default in [settings] is {type(default).__name__}",
                          f"a value of type {type(default).__name__}")
    return float(v) if isinstance(default, float) else v


def _check_command(table: TomlTable, command: Any) -> tuple[str, ...]:
    key = "command"
    if not isinstance(command, list) or not command or not all(isinstance(a, str) for a in command):
        raise table.error(key, f"must be a non-empty list of strings (the program and its arguments), got {shown(command)}",
                          '["{python}", "{solver_dir}/my_solver.py", "{input}", "{output}"]')
    used = set()
    for arg in command:
        try:
            fields = [f for _, f, _, _ in string.Formatter().parse(arg) if f is not None]
        except ValueError as err:
            raise table.error(key, f"argument {shown(arg)}: {err}", "{input} {output} {solver_dir} {python}; "
                              "{{ and }} for literal braces") from None
        for f in fields:
            if f not in PLACEHOLDERS:
                raise table.error(key, f"unknown placeholder {{{f[:30]}}} in {shown(arg)}",
                                  " ".join(f"{{{p}}}" for p in PLACEHOLDERS))
            used.add(f)
    if "input" not in used:
        raise table.error(key, "never names the input file", "an argument with {input} (the JSON input's path)")
    if "output" not in used:
        raise table.error(key, "never names the output folder", "an argument with {output} (the output folder)")
    return tuple(command)


def _check_count(table: TomlTable, text: str, settings: dict[str, Any]) -> None:
    numeric = {k for k, v in settings.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    allowed = f"an expression of {', '.join(COUNT_NAMES + tuple(sorted(numeric)))} with + - * / ^ and " \
              f"{', '.join(COUNT_FUNCTIONS)}"
    try:
        tree = ast.parse(text.replace("^", "**"), mode="eval")
    except SyntaxError:
        raise table.error("element_count", f"{shown(text)} is not an expression", allowed) from None
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id not in COUNT_NAMES and node.id not in numeric \
                and node.id not in COUNT_FUNCTIONS:
            raise table.error("element_count", f"unknown name {shown(node.id, 30)}", allowed)
        if not isinstance(node, (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Call, ast.Load,
                                 ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.USub, ast.UAdd, ast.FloorDiv)):
            raise table.error("element_count", f"{shown(text)} uses {type(node).__name__}", allowed)
        if isinstance(node, ast.Call) and (not isinstance(node.func, ast.Name) or node.func.id not in COUNT_FUNCTIONS
                                           or node.keywords):
            raise table.error("element_count", f"{shown(text)} calls something else than {', '.join(COUNT_FUNCTIONS)}",
                              allowed)
        if isinstance(node, ast.Constant) and (isinstance(node.value, bool) or not isinstance(node.value, (int, float))):
            raise table.error("element_count", f"{shown(text)} holds a constant that is not a number", allowed)


def _evaluate(node: ast.AST, values: dict[str, float]) -> float:
    """The checked element-count expression (see :func:`_check_count`); overflow gives inf."""
    try:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return float(values[node.id])
        if isinstance(node, ast.UnaryOp):
            v = _evaluate(node.operand, values)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Call):
            return float(COUNT_FUNCTIONS[node.func.id](*[_evaluate(a, values) for a in node.args]))
        a, b = _evaluate(node.left, values), _evaluate(node.right, values)
        op = node.op
        if isinstance(op, ast.Add):
            return a + b
        if isinstance(op, ast.Sub):
            return a - b
        if isinstance(op, ast.Mult):
            return a * b
        if isinstance(op, ast.Div):
            return a / b if b else math.inf
        if isinstance(op, ast.FloorDiv):
            return a // b if b else math.inf
        return a ** b if abs(b) < 64 else math.inf
    except (OverflowError, ValueError, TypeError, ZeroDivisionError):
        return math.inf


def load_description(path: str | Path) -> SolverDescription:
    """Read and check a solver description file."""
    path = Path(path).expanduser().resolve()
    raw = read_toml(path, "a solver description file")
    top = TomlTable(raw, path).allow(*TOP_KEYS)
    name = top.text("name", nonempty=True, allowed=NAME_RULE)
    if not is_name(name):
        raise top.error("name", f"{shown(name, 40)} is not a usable solver name", NAME_RULE)
    version = top.raw("version")
    if isinstance(version, (int, float)) and not isinstance(version, bool):
        version = str(version)
    if not isinstance(version, str) or not version.strip():
        raise top.error("version", f"must be a string, got {shown(version)}", 'e.g. "1.0"')
    description = top.text("description", "", required=False)
    command = _check_command(top, top.raw("command"))
    time_limit = top.number("time_limit_s", minimum=TIME_LIMIT_RANGE[0], maximum=TIME_LIMIT_RANGE[1],
                            allowed=f"{TIME_LIMIT_RANGE[0]:g} <= seconds <= {TIME_LIMIT_RANGE[1]:g}")
    rate = top.number("motion_sample_rate_hz", 1000.0, minimum=MOTION_RATE_RANGE[0], maximum=MOTION_RATE_RANGE[1])

    settings: dict[str, Any] = {}
    st = top.table("settings", required=False)
    if st is not None:
        for key, v in st.data.items():
            if not is_name(key):
                raise st.error(key, "is not a usable setting name", NAME_RULE)
            settings[key] = _setting_value(st, key, v)
    helps: dict[str, str] = {}
    ht = top.table("settings_help", required=False)
    if ht is not None:
        for key, v in ht.data.items():
            if key not in settings:
                raise ht.error(key, "documents a setting that [settings] does not have", ", ".join(settings) or "none")
            if not isinstance(v, str):
                raise ht.error(key, f"must be a string, got {type(v).__name__}")
            helps[key] = v
    choices: dict[str, tuple[str, ...]] = {}
    ct = top.table("choices", required=False)
    if ct is not None:
        for key, v in ct.data.items():
            if not isinstance(settings.get(key), str) or isinstance(settings.get(key), bool):
                raise ct.error(key, "is not a text setting of [settings]",
                               ", ".join(k for k, d in settings.items() if isinstance(d, str)) or "none")
            if not isinstance(v, list) or not v or not all(isinstance(c, str) for c in v) or settings[key] not in v:
                raise ct.error(key, f"must be a list of strings holding the default {shown(settings[key])}")
            choices[key] = tuple(v)
    ranges: dict[str, tuple[float, float]] = {}
    rt = top.table("ranges", required=False)
    if rt is not None:
        for key in rt.data:
            d = settings.get(key)
            if isinstance(d, bool) or not isinstance(d, (int, float)):
                raise rt.error(key, "is not a number setting of [settings]",
                               ", ".join(k for k, x in settings.items() if isinstance(x, (int, float))
                                         and not isinstance(x, bool)) or "none")
            lo, hi = rt.pair(key)
            if not lo <= d <= hi:
                raise rt.error(key, f"[{lo:g}, {hi:g}] does not hold the default {d:g}")
            ranges[key] = (lo, hi)
    profiles: dict[str, dict[str, Any]] = {}
    pt = top.table("profiles", required=False)
    if pt is not None:
        from workbench.solvers.base import PROFILES

        pt.allow(*PROFILES)
        for profile in pt.data:
            sub = pt.table(profile)
            changed = {}
            for key, v in sub.data.items():
                if key not in settings:
                    raise sub.error(key, "is not a setting of [settings]", ", ".join(settings) or "none")
                changed[key] = _typed_like(sub, key, v, settings[key])
            profiles[profile] = changed
    res = settings.get("resolution")
    if res is not None and (isinstance(res, bool) or not isinstance(res, (int, float)) or res <= 0):
        raise st.error("resolution", f"must be a positive number of metres, got {shown(res)}",
                       "the particle spacing or cell size in m")
    if isinstance(res, int) and not isinstance(res, bool):
        settings["resolution"] = float(res)

    element_count = top.text("element_count", required=False)
    if element_count is not None:
        _check_count(top, element_count, settings)
    element_name = top.text("element_name", "elements", required=False, nonempty=True)
    max_elements = top.integer("max_elements", minimum=1)
    if max_elements is not None and element_count is None:
        raise top.error("max_elements", "needs element_count (how many elements a run has)",
                        'element_count = "water_area / resolution^2"')
    if max_elements is not None and "resolution" not in settings and not any(
            isinstance(v, int) and not isinstance(v, bool) for v in settings.values()):
        raise top.error("max_elements", "needs a setting the count follows", "a resolution setting (m) or an integer setting")
    requires = top.raw("requires", [])
    if not isinstance(requires, list) or not all(isinstance(m, str) and re.fullmatch(r"[A-Za-z_][\w.]*", m)
                                                 for m in requires):
        raise top.error("requires", f"must be a list of Python module names, got {shown(requires)}", '["pysph"]')
    install = top.text("install", "", required=False)

    place = top.table("workbench", required=False)
    plan_order, report_order, reference_rank, colour, line_style = 100, 200, None, None, "-"
    if place is not None:
        place.allow(*WORKBENCH_KEYS)
        in_plan = place.boolean("plan", True)
        plan_order = place.integer("plan_order", 100, minimum=0) if in_plan else None
        report_order = place.integer("report_order", 200, minimum=0)
        reference_rank = place.integer("reference_rank", minimum=0)
        colour = place.text("colour", required=False)
        line_style = place.text("line_style", "-", choices=("-", "--", "-.", ":"))
    return SolverDescription(path, name, version.strip(), description or "", command, time_limit, rate, settings,
                             helps, profiles, choices, ranges, element_name, element_count, max_elements, tuple(requires),
                             install or "", plan_order, report_order, reference_rank, colour, line_style,
                             hashlib.sha256(path.read_bytes()).hexdigest())


def description_files(folder: Path) -> list[Path]:
    """The solver description files of a folder (``*.toml``, sorted by name)."""
    return sorted(p for p in Path(folder).glob("*.toml") if p.is_file())
