"""Strict TOML input, one name rule, and the small helpers of every input message.

Case files (:mod:`workbench.model.case`), experiment sources (:mod:`workbench.experiment.source`)
and outside solvers' description files are all read through :func:`read_toml` and
:class:`TomlTable`, so all refuse bad input the same way: one :class:`~workbench.errors.InputError`
line naming the file, the key and what is allowed. :class:`TomlTable` gives typed access to one
table, refuses unknown keys up front and remembers which keys were read, so that
:meth:`TomlTable.finish` can refuse a key that was given but means nothing where it stands.
:data:`NAME_PATTERN` is the one rule for names (cases, probes, curves): they become run-directory and
CSV column names. The paths of such files are resolved by :mod:`.paths`, their tables read by
:mod:`.tables`.
"""

from __future__ import annotations

import datetime
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Sequence

from workbench.errors import InputError

#: the largest TOML input (case file, source.toml) read: ours are 2 to 20 kB
MAX_TOML_BYTES = 1 << 20

#: the one rule for names that become file or column names (case, probe and curve names)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z")
NAME_RULE = "letters, digits, '_', '-', '.', starting with a letter or digit, at most 64 characters"
#: a TOML key this tame is named as it is; any other is quoted and cut
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,64}\Z")


# --------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------


def is_name(value: Any) -> bool:
    return isinstance(value, str) and NAME_PATTERN.match(value) is not None


def type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (datetime.date, datetime.time)):
        return "a date-time"
    return {dict: "a table", list: "an array", str: "a string", int: "an integer",
            float: "a number"}.get(type(v), type(v).__name__)


def shown(v: Any, limit: int = 60) -> str:
    """A value of a parsed TOML file for a message: its repr, cut to ``limit`` characters."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def key_text(k: str) -> str:
    """A TOML key as written in a message (a quoted key that is not a bare key is shown as repr)."""
    return k if _BARE_KEY.match(k) else shown(k, 40)


def ceil_significant(x: float, digits: int = 3) -> float:
    """x rounded up to ``digits`` significant digits (so a stated lower bound is on the safe side)."""
    if not (math.isfinite(x) and x > 0):
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.ceil(x / scale - 1e-9) * scale


def floor_significant(x: float, digits: int = 3) -> float:
    if not (math.isfinite(x) and x > 0):
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / scale + 1e-9) * scale


# --------------------------------------------------------------------------------------------
# TOML
# --------------------------------------------------------------------------------------------


def read_toml(path: Path, what: str = "a TOML file") -> dict:
    """Parse a TOML file of at most MAX_TOML_BYTES; any failure is one InputError on the file."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_TOML_BYTES:
            raise InputError(path, None, f"is {size:,} bytes, too large for {what}",
                             f"at most {MAX_TOML_BYTES:,} bytes")
        data = path.read_bytes()
    except OSError as err:
        raise InputError(path, None, f"cannot be read ({err.strerror or type(err).__name__})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, None, "not a UTF-8 text file", what) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, None, f"not valid TOML: {err}") from None
    except RecursionError:
        raise InputError(path, None, "not valid TOML: arrays or tables nested too deeply") from None


class TomlTable:
    """Typed access to one TOML table: refuses unknown keys, remembers the keys it handed out.

    ``prefix`` is the table's place in the file ("", "tank.", "probes[0].", "curve[2]."); every
    error names ``source`` and ``prefix + key``.
    """

    def __init__(self, data: Any, source: Path | str | None, prefix: str = "", *, what: str | None = None):
        self.source = source
        self.prefix = prefix
        self.used: set[str] = set()
        self.allowed: tuple[str, ...] | None = None
        if not isinstance(data, dict):
            where = prefix.rstrip(".") or None
            raise InputError(source, where, f"must be {what or 'a table'}, got {type_name(data)}")
        self.data = data

    # ---- keys --------------------------------------------------------------------------------

    def key(self, name: str) -> str:
        return f"{self.prefix}{key_text(name)}"

    def error(self, name: str | None, problem: str, allowed: str | None = None) -> InputError:
        key = self.key(name) if name is not None else (self.prefix.rstrip(".") or None)
        return InputError(self.source, key, problem, allowed)

    def has(self, name: str) -> bool:
        return name in self.data

    def allow(self, *names: str) -> "TomlTable":
        """Refuse any key not in ``names`` (the first one in file order), listing the allowed keys."""
        self.allowed = tuple(names)
        for k in self.data:
            if k not in names:
                raise self.error(k, "unknown key", ", ".join(names))
        return self

    def finish(self) -> None:
        """Refuse a key that was given but never read (it means nothing where it stands)."""
        for k in self.data:
            if k not in self.used:
                raise self.error(k, "unknown key here", ", ".join(sorted(self.used)) or "none")

    def raw(self, name: str, default: Any = None) -> Any:
        self.used.add(name)
        return self.data.get(name, default)

    # ---- typed values ------------------------------------------------------------------------

    def _missing(self, name: str, allowed: str) -> InputError:
        return self.error(name, "missing", allowed)

    def number(self, name: str, default: float | None = None, *, required: bool = True,
               minimum: float | None = None, maximum: float | None = None, above: float | None = None,
               below: float | None = None, allowed: str | None = None) -> float | None:
        """A finite number, within [minimum, maximum] and (above, below) where given."""
        self.used.add(name)
        bounds = _range_text(minimum, maximum, above, below)
        if name not in self.data:
            if default is not None or not required:
                return default
            raise self._missing(name, allowed or ("a number " + bounds).strip())
        v = self.data[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(name, f"must be a number, got {type_name(v)} {shown(v)}", allowed or bounds or None)
        try:
            x = float(v)
        except OverflowError:
            raise self.error(name, "is too large a number", allowed or bounds or "a finite number") from None
        if not math.isfinite(x):
            raise self.error(name, f"must be finite, got {x}", allowed or bounds or "a finite number")
        for ok, text in ((minimum is None or x >= minimum, f">= {minimum:g}" if minimum is not None else ""),
                         (maximum is None or x <= maximum, f"<= {maximum:g}" if maximum is not None else ""),
                         (above is None or x > above, f"> {above:g}" if above is not None else ""),
                         (below is None or x < below, f"< {below:g}" if below is not None else "")):
            if not ok:
                raise self.error(name, f"must be {text}, got {x:g}", allowed or bounds)
        return x

    def integer(self, name: str, default: int | None = None, *, minimum: int | None = None,
                maximum: int | None = None, allowed: str | None = None) -> int | None:
        self.used.add(name)
        bounds = _range_text(minimum, maximum, None, None)
        if name not in self.data:
            if default is not None:
                return default
            return None
        v = self.data[name]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name, f"must be an integer, got {type_name(v)} {shown(v)}", allowed or bounds or None)
        if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
            raise self.error(name, f"must be an integer {bounds}, got {shown(v, 30)}", allowed or bounds)
        return v

    def text(self, name: str, default: str | None = None, *, required: bool = True,
             choices: Sequence[str] | None = None, nonempty: bool = False,
             placeholder: str | None = None, allowed: str | None = None) -> str | None:
        """A string; ``choices`` limits it, ``nonempty`` refuses blank text, and a value starting
        with ``placeholder`` (a stub's "TODO") is refused as not filled in."""
        self.used.add(name)
        listed = " | ".join(f'"{c}"' for c in choices) if choices else None
        if name not in self.data:
            if default is not None or not required:
                return default
            raise self._missing(name, listed or allowed or ("a non-empty string" if nonempty else "a string"))
        v = self.data[name]
        if not isinstance(v, str) or (nonempty and not v.strip()):
            kind = "a non-empty string" if nonempty else "a string"
            raise self.error(name, f"must be {kind}, got {type_name(v)} {shown(v)}", listed or allowed)
        if choices is not None and v not in choices:
            raise self.error(name, f"unknown value {shown(v)}", listed)
        if placeholder and v.strip().upper().startswith(placeholder):
            raise self.error(name, f"not filled in (still the placeholder {shown(v.strip(), 40)})",
                             "the real value: a curve without provenance is not used")
        return v

    def boolean(self, name: str, default: bool) -> bool:
        self.used.add(name)
        v = self.data.get(name, default)
        if not isinstance(v, bool):
            raise self.error(name, f"must be true or false, got {type_name(v)} {shown(v)}")
        return v

    def pair(self, name: str, *, required: bool = True) -> tuple[float, float] | None:
        """Two finite numbers [a, b]."""
        self.used.add(name)
        if name not in self.data:
            if not required:
                return None
            raise self._missing(name, "[a, b] (two numbers)")
        v = self.data[name]
        if (not isinstance(v, list) or len(v) != 2
                or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)):
            raise self.error(name, f"must be two numbers [a, b], got {shown(v)}")
        try:
            a, b = float(v[0]), float(v[1])
        except OverflowError:
            raise self.error(name, "holds too large a number", "two finite numbers [a, b]") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise self.error(name, f"must be two finite numbers, got {shown(v)}")
        return a, b

    def numbers(self, name: str, default: tuple = (), *, max_items: int | None = None) -> tuple[float, ...]:
        """A list of finite numbers (at most ``max_items``)."""
        self.used.add(name)
        if name not in self.data:
            return default
        v = self.data[name]
        if not isinstance(v, list) or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v):
            raise self.error(name, f"must be a list of numbers, got {type_name(v)} {shown(v)}")
        if max_items is not None and len(v) > max_items:
            raise self.error(name, f"{len(v):,} values", f"at most {max_items:,}")
        out = []
        for i, a in enumerate(v):
            try:
                x = float(a)
            except OverflowError:
                raise self.error(name, f"value {i + 1} is too large a number", "finite numbers") from None
            if not math.isfinite(x):
                raise self.error(name, f"value {i + 1} is {x}", "finite numbers")
            out.append(x)
        return tuple(out)

    def table(self, name: str, *, required: bool = True, what: str | None = None) -> "TomlTable | None":
        """A sub-table ``[prefix.name]`` (None when absent and not required)."""
        self.used.add(name)
        if name not in self.data:
            if not required:
                return None
            raise self.error(name, "missing section", what or f"[{self.prefix}{name}]")
        return TomlTable(self.data[name], self.source, f"{self.prefix}{name}.", what=what)

    def tables(self, name: str, *, required: bool = True, max_items: int | None = None,
               allowed: str | None = None, first: int = 0) -> list["TomlTable"]:
        """An array of tables ``[[prefix.name]]``: one TomlTable per entry, prefix ``name[i].``
        (i counted from ``first``: case files count from 0, experiment sources from 1)."""
        self.used.add(name)
        if name not in self.data:
            if required:
                raise self._missing(name, allowed or f"one or more [[{self.prefix}{name}]] tables")
            return []
        v = self.data[name]
        if not isinstance(v, list) or not v or not all(isinstance(e, dict) for e in v):
            got = "an empty array" if isinstance(v, list) and not v else type_name(v)
            raise self.error(name, f"must be an array of tables [[{self.prefix}{name}]], got {got}", allowed)
        if max_items is not None and len(v) > max_items:
            raise self.error(name, f"{len(v):,} entries", f"at most {max_items:,}")
        return [TomlTable(e, self.source, f"{self.prefix}{name}[{i}].") for i, e in enumerate(v, start=first)]

    def free_form(self, name: str) -> None:
        """A free-form value: nested tables and arrays whose leaves are text, numbers or booleans."""
        self.used.add(name)
        if name in self.data:
            _check_free_form(self.data[name], self.source, self.key(name))


def _range_text(minimum, maximum, above, below) -> str:
    lo = f"{minimum:g} <= " if minimum is not None else (f"{above:g} < " if above is not None else "")
    hi = f" <= {maximum:g}" if maximum is not None else (f" < {below:g}" if below is not None else "")
    return f"{lo}value{hi}" if lo or hi else ""


def _check_free_form(v: Any, source, key: str) -> None:
    if isinstance(v, dict):
        for k, sub in v.items():
            _check_free_form(sub, source, f"{key}.{key_text(k)}")
    elif isinstance(v, list):
        for i, sub in enumerate(v):
            _check_free_form(sub, source, f"{key}[{i}]")
    elif isinstance(v, float) and not math.isfinite(v):
        raise InputError(source, key, f"must be finite, got {v}", "text, finite numbers, arrays or tables")
    elif not isinstance(v, (str, int, float, bool)):
        raise InputError(source, key, f"unsupported value {type_name(v)}", "text, numbers, arrays or tables")


