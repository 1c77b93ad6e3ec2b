"""One numeric-CSV reader for every table the workbench reads (motion tables, experiment curves,
registers, stored peaks).

:func:`read_numeric_csv` reads a CSV table ('#' comments, one header line, then rows) with a row
limit, header checks, finite numbers and, optionally, a strictly increasing column. Its messages give
line numbers and column names, never the text of a file that is not a valid table.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from workbench.errors import InputError

from .paths import file_kind

#: the largest CSV table read (a 1-million-row table of four columns is ~40 MB)
MAX_CSV_BYTES = 128 << 20
#: the most data rows of a CSV table: 50 s of a 20 kHz record
MAX_TABLE_ROWS = 1_000_000
#: the most columns of a CSV table
MAX_TABLE_COLUMNS = 256
#: header fields this tame are named back in messages; any other header line is not shown
_HEADER_FIELD = re.compile(r"[A-Za-z0-9_.()%/\[\] +-]{1,64}\Z")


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

