"""One checker for every input file: strict TOML tables, one name rule, paths kept to their folder,
and one numeric-CSV reader.

Case files (:mod:`workbench.model.case`) and experiment sources (:mod:`workbench.experiment.source`)
are both read through this module, so both refuse bad input the same way: one
:class:`~workbench.errors.InputError` line naming the file, the key and what is allowed.

- :func:`read_toml` reads a TOML file of bounded size; :class:`TomlTable` gives typed access to one
  of its tables, refuses unknown keys up front and remembers which keys were read, so that
  :meth:`TomlTable.finish` can refuse a key that was given but means nothing where it stands.
- :data:`NAME_PATTERN` is the one rule for names (cases, probes, curves): they become run-directory
  and CSV column names.
- :func:`resolve_inside` turns a path written in a file into a path inside that file's folder (or a
  data folder the user named explicitly: ``workbench --data-dir DIR`` or ``WORKBENCH_DATA_DIRS``);
  a path that leaves them is refused before anything is read.
- :func:`read_numeric_csv` reads a CSV table ('#' comments, one header line, then rows) with a row
  limit, header checks, finite numbers and, optionally, a strictly increasing column. Its messages
  give line numbers and column names, never the text of a file that is not a valid table.
"""

from __future__ import annotations

import datetime
import io
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from workbench.errors import InputError

#: the largest TOML input (case file, source.toml) read: ours are 2 to 20 kB
MAX_TOML_BYTES = 1 << 20
#: the largest CSV table read (a 1-million-row table of four columns is ~40 MB)
MAX_CSV_BYTES = 128 << 20
#: the most data rows of a CSV table: 50 s of a 20 kHz record
MAX_TABLE_ROWS = 1_000_000
#: the most columns of a CSV table
MAX_TABLE_COLUMNS = 256

#: the one rule for names that become file or column names (case, probe and curve names)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z")
NAME_RULE = "letters, digits, '_', '-', '.', starting with a letter or digit, at most 64 characters"
#: header fields this tame are named back in messages; any other header line is not shown
_HEADER_FIELD = re.compile(r"[A-Za-z0-9_.()%/\[\] +-]{1,64}\Z")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,64}\Z")

#: folder names the user allowed on the command line (workbench --data-dir) for this process
_data_dirs: list[Path] = []
DATA_DIRS_ENV = "WORKBENCH_DATA_DIRS"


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


# --------------------------------------------------------------------------------------------
# paths
# --------------------------------------------------------------------------------------------


def set_data_dirs(folders: Iterable[str | Path] | None) -> None:
    """The extra folders the user allowed on the command line (``workbench --data-dir DIR``).

    They are also added to WORKBENCH_DATA_DIRS, so that the workbench processes this one starts
    (``workbench bench`` runs ``workbench run``) allow them too."""
    out = []
    for f in folders or []:
        p = Path(f).expanduser()
        if not p.is_dir():
            raise InputError(None, "--data-dir", f"folder {str(p)!r} does not exist", "an existing folder")
        out.append(p.resolve())
    _data_dirs[:] = out
    if out:
        inherited = [part for part in os.environ.get(DATA_DIRS_ENV, "").split(os.pathsep) if part.strip()]
        os.environ[DATA_DIRS_ENV] = os.pathsep.join(inherited + [str(p) for p in out])


def data_dirs() -> list[Path]:
    """Folders besides a file's own that its paths may lead into: --data-dir and WORKBENCH_DATA_DIRS."""
    out = list(_data_dirs)
    for part in os.environ.get(DATA_DIRS_ENV, "").split(os.pathsep):
        if part.strip():
            p = Path(part.strip()).expanduser()
            if p.is_dir():
                out.append(p.resolve())
    return out


def resolve_inside(text: Any, base: Path, source, key: str, what: str) -> Path:
    """The path ``text`` (relative to ``base``) if it stays inside ``base`` or a data folder.

    Symbolic links are followed before the check, so a link out of the folder is refused like an
    absolute path or ``..``; nothing is opened or even tested for existence before that.
    """
    if not isinstance(text, str) or not text.strip():
        raise InputError(source, key, f"must be a path, got {type_name(text)} {shown(text)}", what)
    if "\x00" in text:
        raise InputError(source, key, "holds a NUL character", what)
    root = Path(base).resolve()
    p = Path(text)
    try:
        target = (p if p.is_absolute() else root / p).resolve()
    except (OSError, RuntimeError, ValueError):
        raise InputError(source, key, f"{shown(text, 300)} cannot be resolved (a symbolic-link loop?)", what) from None
    roots = [root] + data_dirs()
    if not any(target == r or target.is_relative_to(r) for r in roots):
        extra = f", or inside {', '.join(str(r) for r in roots[1:])}" if roots[1:] else ""
        raise InputError(source, key, f"{shown(text, 300)} leads outside {root} (not read)",
                         f"a path inside the folder {root}{extra}; allow another folder with "
                         f"`workbench --data-dir DIR` or {DATA_DIRS_ENV}")
    return target


def file_kind(path: Path) -> str | None:
    """'file', 'folder', 'other' or None (missing), without raising on odd paths."""
    try:
        if path.is_file():
            return "file"
        if path.is_dir():
            return "folder"
        return "other" if path.exists() else None
    except (OSError, ValueError):
        return None


# --------------------------------------------------------------------------------------------
# CSV tables
# --------------------------------------------------------------------------------------------


@dataclass
class CsvTable:
    """A CSV table as read: its header, the requested columns, and the file line of each row."""

    file: Path
    header: list[str]
    columns: dict[str, np.ndarray]
    text: dict[str, list[str]] = field(default_factory=dict)
    lines: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.lines)


class _TableError(Exception):
    def __init__(self, where: str | None, problem: str, allowed: str | None = None):
        self.where, self.problem, self.allowed = where, problem, allowed


def _header_shown(fields: list[str]) -> str | None:
    if len(fields) <= 32 and all(_HEADER_FIELD.match(f) for f in fields):
        return ",".join(fields)
    return None


def read_numeric_csv(file: Path, numeric: Sequence[str], *, text: Sequence[str] = (),
                     optional_numeric: Sequence[str] = (), optional_text: Sequence[str] = (),
                     source: Path | str | None = None, key: str | None = None,
                     min_rows: int = 2, max_rows: int = MAX_TABLE_ROWS, increasing: str | None = None,
                     allowed: str | None = None, delimiter: str = ",", header_line: int = 1) -> CsvTable:
    """Read a CSV table: '#' comment lines, one header line naming the columns, then one row per line.

    ``delimiter`` separates the fields ("," or a tab); ``header_line`` is the (1-based) line of the
    file where the header may start at the earliest: the lines above it are a title (a register
    kept byte for byte as its source wrote it, e.g. 'Pressure in mBar'), skipped and never echoed.

    ``numeric`` columns must hold finite numbers, ``text`` columns anything (``optional_*``: the same,
    when the header has them); every row has one field per header field; at least ``min_rows`` and at most ``max_rows`` rows; ``increasing`` names a
    column that must increase strictly. Errors are InputErrors on ``source``/``key`` (the entry that
    names the file, e.g. the case's ``motion.table``) with the CSV file and line in the problem, or
    on the CSV file itself when no ``source`` is given. A header is named back only when it looks
    like column names, and a data row never: the text of a file that is not a valid table is not
    echoed.
    """
    file = Path(file)
    try:
        return _read_csv(file, list(numeric), list(text), list(optional_numeric), list(optional_text),
                         min_rows, max_rows, increasing, delimiter, header_line)
    except _TableError as err:
        if source is not None:
            where = f"{err.where}: " if err.where else ""
            raise InputError(source, key, f"{file}: {where}{err.problem}", err.allowed or allowed) from None
        raise InputError(file, err.where, err.problem, err.allowed or allowed) from None


def _read_csv(file: Path, numeric: list[str], text_cols: list[str], optional_numeric: list[str],
              optional_text: list[str], min_rows: int, max_rows: int, increasing: str | None,
              delimiter: str = ",", header_line: int = 1) -> CsvTable:
    kind = file_kind(file)
    if kind != "file":
        what = {None: "does not exist", "folder": "is a folder, not a file", "other": "is not a regular file"}[kind]
        raise _TableError(None, what, "a CSV file")
    try:
        size = file.stat().st_size
        if size > MAX_CSV_BYTES:
            raise _TableError(None, f"is {size:,} bytes", f"a CSV table of at most {MAX_CSV_BYTES:,} bytes")
        data = file.read_bytes()
    except OSError as err:
        raise _TableError(None, f"cannot be read ({err.strerror or type(err).__name__})") from None
    try:
        content = data.decode("utf-8")
    except UnicodeDecodeError:
        raise _TableError(None, "not a UTF-8 text file", "a CSV text table") from None
    del data

    wanted = numeric + text_cols
    rows = [(lineno, s) for lineno, s in enumerate((ln.strip() for ln in content.split("\n")), start=1)
            if s and not s.startswith("#") and lineno >= header_line]
    del content
    if not rows:
        raise _TableError(None, "no header line", f"a header line naming {', '.join(wanted)}")
    header_line, header_text = rows.pop(0)
    header = [f.strip() for f in header_text.split(delimiter)]
    n_fields = len(header)
    shown_header = _header_shown(header)
    if n_fields > MAX_TABLE_COLUMNS:
        raise _TableError(f"line {header_line}", f"the header has {n_fields} fields",
                          f"at most {MAX_TABLE_COLUMNS} columns")
    numeric = numeric + [c for c in optional_numeric if c in header]
    text_cols = text_cols + [c for c in optional_text if c in header]
    missing = [c for c in wanted if c not in header]
    if missing:
        got = f"header: {shown_header}" if shown_header else "the header line is not shown: not column names"
        raise _TableError(f"column {missing[0]!r}", f"missing ({got})", f"a header line naming {', '.join(wanted)}")
    wanted = numeric + text_cols
    doubled = [c for c in wanted if header.count(c) > 1]
    if doubled:
        raise _TableError(f"column {doubled[0]!r}", "named twice in the header", "unique column names")
    index = [header.index(c) for c in wanted]
    if len(rows) > max_rows:
        raise _TableError(None, f"more than {max_rows:,} data rows", f"at most {max_rows:,} rows")
    if len(rows) < min_rows:
        raise _TableError(None, f"only {len(rows)} data row(s)", f"at least {min_rows} rows")

    array = None if text_cols else _parse_fast(rows, n_fields, index, delimiter)
    texts: list[list[str]] = []
    if array is None:  # the row-by-row reader: precise messages, and text columns
        array, texts = _parse_rows(rows, n_fields, numeric, index, bool(text_cols), delimiter)
    columns = {c: array[:, j].copy() for j, c in enumerate(numeric)}
    line_numbers = np.fromiter((lineno for lineno, _ in rows), dtype=np.int64, count=len(rows))
    if increasing is not None:
        t = columns[increasing]
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise _TableError(increasing, f"time is not increasing at data row {i + 1} "
                              f"(line {line_numbers[i]}: {t[i]:g} after {t[i - 1]:g})",
                              f"strictly increasing {increasing} (sort the rows)")
    text = {c: [row[j] for row in texts] for j, c in enumerate(text_cols)}
    return CsvTable(file, header, columns, text, line_numbers)


def _parse_fast(rows: list[tuple[int, str]], n_fields: int, index: list[int], delimiter: str = ",") -> np.ndarray | None:
    """All rows at once with numpy's C parser (a million rows in about a second); None when any row
    is not plain: then the row-by-row reader finds and names the problem."""
    if not rows or any(s.count(delimiter) != n_fields - 1 for _, s in rows):
        return None
    try:
        array = np.loadtxt(io.StringIO("\n".join(s for _, s in rows)), delimiter=delimiter, usecols=index, ndmin=2,
                           dtype=float, comments=None)
    except ValueError:
        return None
    if array.shape != (len(rows), len(index)) or not np.all(np.isfinite(array)):
        return None
    return array


def _parse_rows(rows: list[tuple[int, str]], n_fields: int, numeric: list[str], index: list[int],
                with_text: bool, delimiter: str = ",") -> tuple[np.ndarray, list[list[str]]]:
    values: list[list[float]] = []
    texts: list[list[str]] = []
    for lineno, s in rows:
        fields = [f.strip() for f in s.split(delimiter)]
        if len(fields) != n_fields:
            raise _TableError(f"line {lineno}", f"{len(fields)} fields for {n_fields} columns",
                              "one value per column on every row")
        row = []
        for c, i in zip(numeric, index):
            try:
                x = float(fields[i])
            except ValueError:
                raise _TableError(f"line {lineno}", f"not numeric (column {c!r})",
                                  "numbers only after the header") from None
            if not math.isfinite(x):
                raise _TableError(f"line {lineno}", f"holds a non-finite value ({x}) in column {c!r}",
                                  "finite numbers")
            row.append(x)
        values.append(row)
        if with_text:
            texts.append([fields[i] for i in index[len(numeric):]])
    return np.array(values, dtype=float).reshape(len(values), len(numeric)), texts
