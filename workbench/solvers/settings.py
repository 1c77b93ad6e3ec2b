"""A solver's settings, declared once: name, type, default per profile, bounds or choices, unit, help.

Each solver class holds one :class:`SettingTable` (``settings = SettingTable(Setting(...), ...)``).
Everything else is generated from it, so that adding a setting touches one place:

- the defaults of a case and profile (:meth:`SettingTable.defaults`, the runner's starting point);
- ``--set NAME=VALUE``: the value's type (:meth:`Setting.coerce`) and its bounds or choices
  (:meth:`Setting.check`), each refused with one line that names ``--set NAME``, what is wrong and
  what is allowed, before anything is written;
- ``workbench settings SOLVER`` and the settings tables of the docs (:meth:`SettingTable.markdown`).

What a table cannot say by itself (one setting against another, or against the case's tank) stays in
the solver's :meth:`~workbench.solvers.base.Solver.check_settings`, which runs after these checks.

A default is a value, a ``{"default": v, "quick": w}`` per-profile dict, or a function of the case
and the profile (``default_text`` then says in words what it gives, for the listing and the docs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from workbench.errors import InputError
from workbench.model.toml_tables import shown

KINDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
#: the type as the listing and the docs name it
TYPE_NAMES = {bool: "true/false", int: "integer", float: "number", str: "text"}


@dataclass(frozen=True)
class Setting:
    """One setting of a solver (see the module docstring)."""

    name: str
    kind: type
    default: Any
    help: str
    unit: str = ""
    #: the allowed values of a text setting
    choices: tuple[str, ...] = ()
    #: bounds of a number (None: unbounded on that side); ``*_open``: the bound itself is excluded
    minimum: float | None = None
    maximum: float | None = None
    minimum_open: bool = False
    maximum_open: bool = False
    #: the default in words, where it is a function of the case
    default_text: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise TypeError(f"setting {self.name}: kind must be one of bool, int, float, str")
        if self.choices and self.kind is not str:
            raise TypeError(f"setting {self.name}: choices are for text settings")

    # ---- the default ------------------------------------------------------------------------------

    def default_for(self, case, profile: str) -> Any:
        d = self.default
        if callable(d):
            return d(case, profile)
        if isinstance(d, dict):
            return d.get(profile, d["default"])
        return d

    def default_shown(self) -> str:
        """The default as the listing and the docs show it."""
        if self.default_text:
            return self.default_text
        d = self.default
        if isinstance(d, dict):
            rest = ", ".join(f"{k}: {value_text(v)}" for k, v in d.items() if k != "default")
            return f"{value_text(d['default'])} ({rest})" if rest else value_text(d["default"])
        return value_text(d)

    # ---- the checks ---------------------------------------------------------------------------------

    @property
    def key(self) -> str:
        return f"--set {self.name}"

    @property
    def type_name(self) -> str:
        """The type as the listing and the docs name it."""
        return TYPE_NAMES[self.kind]

    def coerce(self, value: Any) -> Any:
        """``value`` as this setting's type (an integer stands for a number), or InputError."""
        kind = self.kind
        if value is None:
            raise InputError(None, self.key, "has no value (None)", KINDS[kind])
        if kind is bool:
            if isinstance(value, bool):
                return value
            raise InputError(None, self.key, f"must be true or false, got {shown(value)}", "true | false")
        if kind is int:
            if isinstance(value, int) and not isinstance(value, bool):
                if abs(value) >= 2**63:  # compiled loops and OpenFOAM take 64-bit integers
                    raise InputError(None, self.key, "is too large an integer", "|value| < 2^63")
                return value
            raise InputError(None, self.key, f"must be an integer, got {shown(value)}", self.allowed())
        if kind is float:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                try:
                    number = float(value)
                except OverflowError:
                    number = math.inf
                if not math.isfinite(number):
                    raise InputError(None, self.key, f"must be a finite number, got {shown(value)}", self.allowed())
                return number
            raise InputError(None, self.key, f"must be a number, got {shown(value)}", self.allowed())
        if isinstance(value, str):
            return value
        raise InputError(None, self.key, f"must be a string, got {shown(value)}", self.allowed())

    def allowed(self) -> str:
        """What is allowed, in words: the choices, or the bounds ("0 < value <= 1", "an integer >= 1")."""
        if self.choices:
            return " | ".join(self.choices)
        lo, hi = self.minimum, self.maximum
        noun = KINDS[self.kind]
        lo_op = "<" if self.minimum_open else "<="
        hi_op = "<" if self.maximum_open else "<="
        if lo is not None and hi is not None:
            return f"{_number_text(lo)} {lo_op} value {hi_op} {_number_text(hi)}"
        if lo is not None:
            return f"{noun} {'>' if self.minimum_open else '>='} {_number_text(lo)}"
        if hi is not None:
            return f"{noun} {hi_op} {_number_text(hi)}"
        return noun

    def check(self, value: Any) -> None:
        """Raise InputError when ``value`` (already coerced) is outside the choices or bounds."""
        if self.choices:
            if value not in self.choices:
                raise InputError(None, self.key, f"unknown value {shown(value)}", self.allowed())
            return
        if self.kind not in (int, float):
            return
        lo, hi = self.minimum, self.maximum
        below = lo is not None and (value <= lo if self.minimum_open else value < lo)
        above = hi is not None and (value >= hi if self.maximum_open else value > hi)
        if below or above:
            raise InputError(None, self.key, f"must be {self._interval()}, got {shown(value)}", self.allowed())

    def _interval(self) -> str:
        """The bounds as a relation or an interval: "> 0", ">= 1", "in [0, 1]", "in (0, 0.5)"."""
        lo, hi = self.minimum, self.maximum
        if lo is not None and hi is not None:
            return (f"in {'(' if self.minimum_open else '['}{_number_text(lo)}, {_number_text(hi)}"
                    f"{')' if self.maximum_open else ']'}")
        if lo is not None:
            return f"{'>' if self.minimum_open else '>='} {_number_text(lo)}"
        return f"{'<' if self.maximum_open else '<='} {_number_text(hi)}"


def _number_text(x: float) -> str:
    return f"{x:g}"


def value_text(v: Any) -> str:
    """A setting's value as the listing and the docs show it (TOML-like: true, 0.2, "text")."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, str):
        return f'"{v}"'
    return str(v)


class SettingTable:
    """The ordered settings of one solver (see the module docstring)."""

    def __init__(self, *settings: Setting):
        self._by_name: dict[str, Setting] = {}
        for s in settings:
            if s.name in self._by_name:
                raise TypeError(f"setting {s.name} is declared twice")
            self._by_name[s.name] = s

    @classmethod
    def from_defaults(cls, defaults: dict[str, Any], help: dict[str, str] | None = None) -> "SettingTable":
        """A table of plain settings, each typed as its default (a small or a test solver)."""
        help = help or {}
        return cls(*(Setting(k, type(v), v, help.get(k, "(no help given)")) for k, v in defaults.items()))

    def __iter__(self):
        return iter(self._by_name.values())

    def __len__(self) -> int:
        return len(self._by_name)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Setting:
        return self._by_name[name]

    def names(self) -> list[str]:
        return list(self._by_name)

    def plus(self, *settings: Setting) -> "SettingTable":
        """This table with further settings appended (a subclass's own)."""
        return SettingTable(*self, *settings)

    def with_defaults(self, **defaults: Any) -> "SettingTable":
        """This table with other defaults for some settings (a variant of a solver)."""
        unknown = set(defaults) - set(self._by_name)
        if unknown:
            raise TypeError(f"no such settings: {', '.join(sorted(unknown))}")
        return SettingTable(*(replace(s, default=defaults[s.name]) if s.name in defaults else s for s in self))

    def defaults(self, case, profile: str) -> dict[str, Any]:
        return {s.name: s.default_for(case, profile) for s in self}

    def apply(self, settings: dict[str, Any], overrides: dict[str, Any], solver: str) -> dict[str, Any]:
        """``settings`` updated by ``overrides``, each named, coerced to its type; unknown names refused."""
        out = dict(settings)
        for key, value in overrides.items():
            if key not in self._by_name:
                raise InputError(None, f"--set {shown(key, 40)}", f"solver {solver} has no setting {shown(key, 40)}",
                                 ", ".join(sorted(self._by_name)) or "none")
            out[key] = self._by_name[key].coerce(value)
        return out

    def check(self, settings: dict[str, Any]) -> None:
        """Every declared setting against its choices or bounds."""
        for s in self:
            if s.name in settings:
                s.check(settings[s.name])

    def markdown(self) -> str:
        """The table as Markdown (docs/*.md carry it between generated-table markers)."""
        return markdown_table({"default": self})


def markdown_table(tables: dict[str, SettingTable]) -> str:
    """One Markdown table of one or more solvers' settings: a default column per solver (a setting a
    solver lacks: "-"), then what is allowed, the unit and the help (of the first solver that has it)."""
    names: list[str] = []
    first: dict[str, Setting] = {}
    for table in tables.values():
        for setting in table:
            if setting.name not in first:
                names.append(setting.name)
                first[setting.name] = setting
    heads = list(tables) if len(tables) > 1 else ["default"]
    lines = ["| setting | type | " + " | ".join(f"`{h}`" if len(tables) > 1 else h for h in heads)
             + " | allowed | unit | what it is |", "|---|---|" + "---|" * len(heads) + "---|---|---|"]

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    for name in names:
        s = first[name]
        defaults = [cell(t[name].default_shown()) if name in t else "-" for t in tables.values()]
        lines.append(f"| `{name}` | {s.type_name} | " + " | ".join(defaults)
                     + f" | {cell(s.allowed())} | {s.unit or '-'} | {cell(s.help)} |")
    return "\n".join(lines)


def number(name: str, default: Any, help: str, unit: str = "", *, minimum: float | None = None,
           maximum: float | None = None, minimum_open: bool = False, maximum_open: bool = False,
           default_text: str = "") -> Setting:
    """A float setting."""
    return Setting(name, float, default, help, unit, minimum=minimum, maximum=maximum, minimum_open=minimum_open,
                   maximum_open=maximum_open, default_text=default_text)


def positive(name: str, default: Any, help: str, unit: str = "", **kw) -> Setting:
    """A float setting > 0."""
    return number(name, default, help, unit, minimum=0.0, minimum_open=True, **kw)


def fraction(name: str, default: Any, help: str, unit: str = "") -> Setting:
    """A float setting in [0, 1]."""
    return number(name, default, help, unit, minimum=0.0, maximum=1.0)


def integer(name: str, default: Any, help: str, unit: str = "", *, minimum: int | None = None,
            maximum: int | None = None) -> Setting:
    return Setting(name, int, default, help, unit, minimum=minimum, maximum=maximum)


def flag(name: str, default: Any, help: str) -> Setting:
    return Setting(name, bool, default, help)


def choice(name: str, default: Any, choices: tuple[str, ...], help: str) -> Setting:
    return Setting(name, str, default, help, choices=tuple(choices))


def text(name: str, default: Any, help: str) -> Setting:
    return Setting(name, str, default, help)


def resolution(default: Any, help: str, default_text: str = "") -> Setting:
    """The spacing setting every grid and particle solver has (m); its bounds against the tank are the
    solver's own check (they depend on the case)."""
    return positive("resolution", default, help, "m", default_text=default_text)


__all__ = ["Setting", "SettingTable", "value_text", "number", "positive", "fraction", "integer", "flag", "choice", "text",
           "resolution"]
