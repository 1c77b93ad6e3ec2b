"""Experiment sources: a folder with ``source.toml`` (provenance) and CSV curves, loaded and checked.

A source folder holds

- ``source.toml``: where the numbers come from (citation, figure or table, how they were obtained --
  a measured file, or digitised by whom and how --, units, time origin, sampling, uncertainty, licence)
  and one ``[[curve]]`` entry per curve file;
- the curve CSVs: ``#`` comment lines, one header line, then numbers. A *series* file has a time
  column and one column per probe; an *envelope* file has a time column and the columns p_min and
  p_max of one probe (a min/max band, e.g. the extremes of a fast record per time window);
- optionally a peaks file (``[peaks]``): the impact peaks of the curves, stored so a report can list
  them, either detected from a curve with :func:`workbench.compare.peaks.detect_impact_peaks` (then
  ``workbench experiment check`` re-detects and compares) or given by the source.

Everything is checked like a case file: a bad value stops the load with one line naming the file,
the key and what is allowed. Curves come back in SI units (t in s on the simulation's time origin,
gauge pressure in Pa). The format is described for users in docs/experiment.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from workbench.errors import InputError
from workbench.model.toml_tables import NAME_PATTERN, NAME_RULE, TomlTable, is_name, read_toml, shown, type_name
from workbench.model.paths import file_kind, resolve_inside
from workbench.model.tables import MAX_TABLE_COLUMNS, read_numeric_csv

from workbench.files import sha256_of

from .register import REGISTER_KEYS, ImpactRegister, load_register
from .register import summary_lines as register_summary_lines

SOURCE_FILE = "source.toml"
OBTAINED = ("measured", "digitised")
KINDS = ("series", "envelope", "register")
#: factor to seconds
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
#: factor to pascal (mmH2O: the conventional 9.80665 Pa)
PRESSURE_UNITS = {"Pa": 1.0, "hPa": 100.0, "kPa": 1e3, "MPa": 1e6, "mbar": 100.0, "bar": 1e5,
                  "psi": 6894.757293168361, "mmH2O": 9.80665}
#: a value starting like this is an unfilled stub field
PLACEHOLDER = "TODO"

_REQUIRED_TEXT = ("title", "citation", "figure", "how", "licence", "time_origin")
_OPTIONAL_TEXT = ("sampling", "uncertainty", "url", "note")
_TOP_KEYS = _REQUIRED_TEXT + _OPTIONAL_TEXT + ("obtained", "units", "curve", "peaks", "file", "details")
_CURVE_KEYS = ("name", "file", "kind", "probe", "probes", "columns", "units", "time_offset", "p_offset",
               "description", "sampling", "uncertainty")
_DETECTOR_KEYS = ("n_max", "threshold", "baseline", "n_sigma", "n_spread", "min_fraction", "min_separation",
                  "level_window", "max_width")
_PEAK_KEYS = ("file", "curve", "how") + _DETECTOR_KEYS
_FILE_KEYS = ("name", "what", "rows", "bytes", "sha256", "note")
PEAK_FILE_COLUMNS = ("probe", "impact", "t", "p")
#: the one name rule of the workbench (workbench.model.toml_tables); the digitiser checks its names with it
_NAME_RE = NAME_PATTERN
#: limits of a source folder (what a source needs; the CSV row limit is inputs.MAX_TABLE_ROWS)
MAX_CURVES = 100
MAX_FILE_ENTRIES = 1000
MAX_TIME_OFFSET = 1e6  # s
MAX_P_OFFSET = 1e9  # Pa


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------


@dataclass
class ExperimentCurve:
    """One measured curve of one probe, in SI units on the simulation's time origin.

    ``kind`` is "series" (``data`` columns t, p) or "envelope" (t, p_min, p_max); t in s, p gauge Pa.
    ``units`` are the units of the file as declared in source.toml (``{"t": "s", "p": "kPa"}``).
    """

    name: str
    probe: str
    kind: str
    data: pd.DataFrame
    file: Path
    units: dict
    description: str = ""
    time_offset: float = 0.0
    p_offset: float = 0.0
    columns: dict = field(default_factory=dict)

    def signal(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, p) for peak detection: p of a series, the upper bound p_max of an envelope."""
        col = "p" if self.kind == "series" else "p_max"
        return self.data["t"].to_numpy(), self.data[col].to_numpy()

    @property
    def time_range(self) -> tuple[float, float]:
        t = self.data["t"]
        return float(t.iloc[0]), float(t.iloc[-1])


@dataclass
class ExperimentSource:
    """A loaded experiment folder: provenance (``meta`` = parsed source.toml), curves and stored peaks."""

    folder: Path
    meta: dict
    citation: str
    curves: list[ExperimentCurve]
    peaks: pd.DataFrame | None  # columns probe, impact (1-based), t (s), p (Pa) [+ t_start, t_end, rise, curve]
    #: the peaks file named in [peaks] (checked to lie in the folder; None without [peaks])
    peaks_file: Path | None = None
    #: impact registers: the peaks of repeated experiments (``[[curve]] kind = "register"``)
    registers: list[ImpactRegister] = field(default_factory=list)

    def register_for(self, probe: str) -> ImpactRegister | None:
        """The first register declared for ``probe``, or None."""
        return next((r for r in self.registers if r.probe == probe), None)

    def curve_for(self, probe: str) -> ExperimentCurve | None:
        """The first curve declared for ``probe`` (declare the one to compare with first), or None."""
        for c in self.curves:
            if c.probe == probe:
                return c
        return None

    def curves_for(self, probe: str) -> list[ExperimentCurve]:
        return [c for c in self.curves if c.probe == probe]

    def curve(self, name: str) -> ExperimentCurve:
        for c in self.curves:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def probes(self) -> list[str]:
        out: list[str] = []
        for c in self.curves:
            if c.probe not in out:
                out.append(c.probe)
        return out

    @property
    def title(self) -> str:
        return self.meta["title"]

    def text(self, key: str, default: str = "not stated") -> str:
        """A provenance field of source.toml (figure, how, licence, time_origin, sampling, ...)."""
        return self.meta.get(key, default)

    @property
    def peak_settings(self) -> dict:
        """The [peaks] table of source.toml ({} when there is none)."""
        return dict(self.meta.get("peaks", {}))

    def peaks_for(self, probe: str) -> pd.DataFrame | None:
        if self.peaks is None:
            return None
        return self.peaks[self.peaks["probe"] == probe].reset_index(drop=True)

    def summary_lines(self, indent: str = "  ") -> list[str]:
        """What `workbench show` prints about the source: provenance, curves and peaks."""
        return summary_lines(self, indent)


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------


def experiment_for_case(case) -> ExperimentSource | None:
    """The case's experiment source, or None when its ``[experiment]`` table names none.

    Also checks that every curve and stored peak measures a probe the case has.
    """
    folder = case.experiment.source
    if folder is None:
        return None
    src = load_experiment(folder)
    names = case.probe_names
    for probe in (src.probes + [r.probe for r in src.registers]
                  + ([] if src.peaks is None else sorted(set(src.peaks["probe"])))):
        if probe not in names:
            raise InputError(src.folder / SOURCE_FILE, "probe",
                             f"the experiment measures probe {probe!r}, which case {case.name!r} does not have",
                             ", ".join(names))
    return src


def load_experiment(folder: str | Path, *, peaks_file_required: bool = True) -> ExperimentSource:
    """Load and validate an experiment folder (``source.toml`` + curve CSVs + optional peaks file).

    Every file the source names must lie inside ``folder`` (or a ``--data-dir`` folder); a path that
    leads out of it is refused before it is read. ``peaks_file_required=False`` lets a missing peaks
    file through (``peaks`` is then None): that is how `workbench experiment peaks --write` creates it.
    """
    folder = Path(folder).expanduser()
    if file_kind(folder) != "folder":
        raise InputError(folder, None, "experiment folder does not exist",
                         "a folder holding source.toml and the curve CSVs")
    folder = folder.resolve()
    path = folder / SOURCE_FILE
    if file_kind(path) != "file":
        raise InputError(path, None, "missing", "a source.toml describing the curves (see docs/experiment.md)")
    meta = read_toml(path, "a source.toml")

    top = TomlTable(meta, path).allow(*_TOP_KEYS)
    for key in _REQUIRED_TEXT:
        top.text(key, nonempty=True, placeholder=PLACEHOLDER)
    for key in _OPTIONAL_TEXT:
        top.text(key, required=False, nonempty=True, placeholder=PLACEHOLDER)
    top.text("obtained", choices=OBTAINED)
    default_units = _units(top, {"t": "s", "p": "Pa"})
    top.free_form("details")
    peaks_table = top.table("peaks", required=False, what="a table [peaks]")
    peaks_name = peaks_table.data.get("file") if peaks_table is not None else None
    for entry in top.tables("file", required=False, max_items=MAX_FILE_ENTRIES, first=1):
        if (not peaks_file_required and entry.data.get("name") == peaks_name
                and isinstance(peaks_name, str) and file_kind(folder / peaks_name) is None):
            entry.used.update(entry.data)
            continue
        _check_file_entry(entry, folder)

    curves: list[ExperimentCurve] = []
    registers: list[ImpactRegister] = []
    for entry in top.tables("curve", required=True, max_items=MAX_CURVES, first=1):
        if entry.data.get("kind") == "register":
            entry.allow(*REGISTER_KEYS)
            loaded = [load_register(entry, folder, _units(entry, default_units), PRESSURE_UNITS, MAX_P_OFFSET,
                                    PLACEHOLDER)]
        else:
            loaded = _load_curve(entry, folder, default_units)
        for c in loaded:
            if any(c.name == o.name for o in curves + registers):
                raise entry.error("name", f"curve name {c.name!r} is used twice", "a unique name per curve")
            (registers if isinstance(c, ImpactRegister) else curves).append(c)

    peaks, peaks_file = None, None
    if peaks_table is not None:
        peaks, peaks_file = _load_peaks(peaks_table, folder, curves, peaks_file_required)
    top.finish()
    return ExperimentSource(folder=folder, meta=meta, citation=meta["citation"], curves=curves, peaks=peaks,
                            peaks_file=peaks_file, registers=registers)


# --------------------------------------------------------------------------------------------
# checks of source.toml
# --------------------------------------------------------------------------------------------


def _units(table: TomlTable, default: dict) -> dict:
    """``units = {t = ..., p = ...}`` of ``table`` over ``default``."""
    if not table.has("units"):
        table.used.add("units")
        return dict(default)
    units = table.table("units", what="a table {t = ..., p = ...}").allow("t", "p")
    out = dict(default)
    for q, known in (("t", TIME_UNITS), ("p", PRESSURE_UNITS)):
        if units.has(q):
            u = units.raw(q)
            if not isinstance(u, str) or u not in known:
                raise units.error(q, f"unknown unit {shown(u)}", " | ".join(known))
            out[q] = u
    units.finish()
    return out


def _count_rows(file: Path) -> int:
    """Non-empty lines that are not '#' comments, streamed."""
    with open(file, "rb") as f:
        return sum(1 for line in f if line.strip() and not line.lstrip().startswith(b"#"))


def _check_file_entry(entry: TomlTable, folder: Path) -> None:
    """[[file]]: a data file of the folder with its facts; bytes/sha256/rows, when given, are verified."""
    entry.allow(*_FILE_KEYS)
    name = entry.text("name", nonempty=True)
    entry.text("what", nonempty=True, placeholder=PLACEHOLDER)
    entry.text("note", required=False, nonempty=True, placeholder=PLACEHOLDER)
    size = entry.integer("bytes", minimum=0)
    rows = entry.integer("rows", minimum=0)
    digest = entry.text("sha256", required=False)
    entry.finish()
    file = resolve_inside(name, folder, entry.source, entry.key("name"), "a file of the source folder")
    if file_kind(file) != "file":
        raise entry.error("name", f"file {name!r} does not exist in {folder}")
    try:
        if size is not None and size != file.stat().st_size:
            raise entry.error("bytes", f"{name} has {file.stat().st_size} bytes, not {size}",
                              "the file as described (was it edited?)")
        if digest is not None and digest.lower() != sha256_of(file):
            raise entry.error("sha256", f"{name} does not match the recorded checksum",
                              "the file as described (was it edited?)")
        if rows is not None and rows != (found := _count_rows(file)):
            raise entry.error("rows", f"{name} has {found} non-comment lines, not {rows}")
    except OSError as err:
        raise entry.error("name", f"{name} cannot be read ({err.strerror or type(err).__name__})") from None


# --------------------------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------------------------


def _load_curve(entry: TomlTable, folder: Path, default_units: dict) -> list[ExperimentCurve]:
    entry.allow(*_CURVE_KEYS)
    fname = entry.text("file", nonempty=True)
    file = resolve_inside(fname, folder, entry.source, entry.key("file"), "a CSV file in the source folder")
    if file_kind(file) != "file":
        raise entry.error("file", f"curve file {fname!r} does not exist in {folder}", "a CSV file in the source folder")
    kind = entry.text("kind", choices=KINDS)
    units = _units(entry, default_units)
    time_offset = entry.number("time_offset", 0.0, minimum=-MAX_TIME_OFFSET, maximum=MAX_TIME_OFFSET,
                               allowed=f"s, |time_offset| <= {MAX_TIME_OFFSET:g}")
    p_offset = entry.number("p_offset", 0.0, minimum=-MAX_P_OFFSET, maximum=MAX_P_OFFSET,
                            allowed=f"Pa, |p_offset| <= {MAX_P_OFFSET:g}")
    description = entry.text("description", required=False, nonempty=True, placeholder=PLACEHOLDER) or ""
    for k in ("sampling", "uncertainty"):
        entry.text(k, required=False, nonempty=True, placeholder=PLACEHOLDER)

    if kind == "envelope":
        if entry.has("probes"):
            raise entry.error("probes", "an envelope curve holds one probe", f'{entry.prefix}probe = "NAME"')
        probes = [_probe_name(entry, "probe", entry.raw("probe"))]
        logical = ["t", "p_min", "p_max"]
    else:
        if entry.has("probe") == entry.has("probes"):
            raise entry.error("probe", "give exactly one of probe or probes",
                              'probe = "NAME" or probes = ["P1", "P2", ...] (one CSV column per probe)')
        key = "probe" if entry.has("probe") else "probes"
        raw = [entry.raw("probe")] if key == "probe" else entry.raw("probes")
        if not isinstance(raw, list) or not raw:
            raise entry.error("probes", f"must be a non-empty array of names, got {type_name(raw)} {shown(raw)}")
        if len(raw) > MAX_TABLE_COLUMNS - 1:
            raise entry.error("probes", f"{len(raw)} probes", f"at most {MAX_TABLE_COLUMNS - 1}")
        probes = [_probe_name(entry, key, p) for p in raw]
        if len(set(probes)) != len(probes):
            raise entry.error("probes", f"a probe is listed twice: {shown(probes)}", "each probe once")
        logical = ["t"] + probes

    header_of = {c: c for c in logical}
    if entry.has("columns"):
        cols = entry.table("columns", what="a table of CSV header names "
                           + "{" + ", ".join(f'{c} = "header"' for c in logical) + "}").allow(*logical)
        for c in logical:
            header_of[c] = cols.text(c, c, nonempty=True)
        cols.finish()
    else:
        entry.used.add("columns")
    if len(set(header_of.values())) != len(header_of):
        raise entry.error("columns", "two columns of the curve read the same CSV column", "one CSV column each")
    stem = _curve_name(entry, file)
    entry.finish()

    table = read_numeric_csv(file, [header_of[c] for c in logical], source=entry.source, key=entry.key("file"),
                             min_rows=2, increasing=header_of["t"])
    t = table.columns[header_of["t"]] * TIME_UNITS[units["t"]] + time_offset
    if np.any(np.diff(t) <= 0):
        raise entry.error("time_offset", f"{file.name}: times stop increasing once converted and offset "
                          f"(spacing below the rounding of t + {time_offset:g} s)", "a smaller time_offset")
    pscale = PRESSURE_UNITS[units["p"]]

    def pressure(col: str) -> np.ndarray:
        p = table.columns[header_of[col]] * pscale + p_offset
        if not np.all(np.isfinite(p)):
            raise entry.error("units", f"{file.name}: column {header_of[col]!r} overflows once converted to Pa",
                              "pressures that fit a double in Pa")
        return p

    out = []
    if kind == "envelope":
        lo, hi = pressure("p_min"), pressure("p_max")
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = int(bad[0])
            raise InputError(entry.source, entry.key("file"),
                             f"{file}: {header_of['p_min']}: p_min > p_max at data row {i + 1} "
                             f"(line {table.lines[i]}: {lo[i]:g} > {hi[i]:g} Pa)", "p_min <= p_max on every row")
        df = pd.DataFrame({"t": t, "p_min": lo, "p_max": hi})
        out.append(ExperimentCurve(stem, probes[0], kind, df, file, units, description, time_offset, p_offset,
                                   header_of))
    else:
        for probe in probes:
            name = stem if len(probes) == 1 else f"{stem}:{probe}"
            df = pd.DataFrame({"t": t, "p": pressure(probe)})
            out.append(ExperimentCurve(name, probe, kind, df, file, units, description, time_offset, p_offset,
                                       {"t": header_of["t"], "p": header_of[probe]}))
    return out


def _probe_name(entry: TomlTable, key: str, v: Any) -> str:
    if not is_name(v):
        raise entry.error(key, "missing" if v is None else f"{shown(v)} is not a probe name",
                          f"the name of a probe of the case ({NAME_RULE})")
    return v


def _curve_name(entry: TomlTable, file: Path) -> str:
    if entry.has("name"):
        name = entry.raw("name")
        if not is_name(name):
            raise entry.error("name", f"{shown(name)} is not a usable curve name", NAME_RULE)
        return name
    entry.used.add("name")
    if not is_name(file.stem):
        raise entry.error("name", f"missing, and the file stem {shown(file.stem)} is not a usable curve name",
                          f'name = "..." ({NAME_RULE})')
    return file.stem


# --------------------------------------------------------------------------------------------
# peaks
# --------------------------------------------------------------------------------------------


def detector_settings(peaks_table: dict) -> dict:
    """The keyword arguments for detect_impact_peaks declared in [peaks] (unset = data-derived)."""
    return {k: peaks_table[k] for k in _DETECTOR_KEYS if k in peaks_table}


def peak_curve_names(peaks_table: dict) -> list[str]:
    """The curve names of [peaks] curve (one name or a list)."""
    names = peaks_table.get("curve", [])
    return names if isinstance(names, list) else [names]


def _load_peaks(peaks: TomlTable, folder: Path, curves: list[ExperimentCurve],
                file_required: bool = True) -> tuple[pd.DataFrame | None, Path]:
    peaks.allow(*_PEAK_KEYS)
    fname = peaks.text("file", nonempty=True)
    peaks.text("how", nonempty=True, placeholder=PLACEHOLDER)
    if peaks.has("curve"):
        raw = peaks.raw("curve")
        names = raw if isinstance(raw, list) else [raw]
        known = [c.name for c in curves]
        if not names or not all(isinstance(n, str) for n in names):
            raise peaks.error("curve", f"must be a curve name or a list of them, got {shown(raw)}", ", ".join(known))
        for n in names:
            if n not in known:
                raise peaks.error("curve", f"unknown curve {shown(n)}", ", ".join(known))
        if len(set(names)) != len(names):
            raise peaks.error("curve", "a curve is listed twice", "each curve once")
    peaks.integer("n_max", minimum=1, maximum=10**6, allowed="a positive integer")
    for key in ("threshold", "baseline"):
        peaks.number(key, required=False, allowed="a finite pressure in the curve's unit")
    peaks.number("n_sigma", required=False, above=0.0, allowed="n_sigma > 0")
    peaks.number("n_spread", required=False, minimum=0.0, allowed="n_spread >= 0")
    peaks.number("min_fraction", required=False, minimum=0.0, below=1.0, allowed="0 <= min_fraction < 1")
    for key in ("min_separation", "level_window", "max_width"):
        peaks.number(key, required=False, minimum=0.0, allowed="a time >= 0 s")
    peaks.finish()
    file = resolve_inside(fname, folder, peaks.source, peaks.key("file"), "a CSV file in the source folder")
    if file_kind(file) is None and not file_required:
        return None, file
    if file_kind(file) != "file":
        raise peaks.error("file", f"peaks file {fname!r} does not exist in {folder}",
                          "a CSV with columns probe, impact, t, p (write it with `workbench experiment peaks "
                          "FOLDER --write`)")
    return read_peaks(file, [c.probe for c in curves], source=peaks.source, key=peaks.key("file")), file


def read_peaks(file: Path, probes: list[str], *, source: Path | str | None = None,
               key: str | None = None) -> pd.DataFrame:
    """A peaks CSV: probe, impact (1-based, consecutive per probe), t (s), p (Pa) [+ t_start, t_end, rise,
    curve]."""
    table = read_numeric_csv(file, ["impact", "t", "p"], text=["probe"], optional_numeric=["t_start", "t_end", "rise"],
                             optional_text=["curve"], source=source, key=key, min_rows=0)

    def bad(where: str, problem: str, allowed: str | None = None) -> InputError:
        if source is not None:
            return InputError(source, key, f"{file}: {where}: {problem}", allowed)
        return InputError(file, where, problem, allowed)

    labels = table.text["probe"]
    for i, probe in enumerate(labels):
        if probe not in probes:
            what = repr(probe) if is_name(probe) else "a value that is not a probe name"
            raise bad(f"line {table.lines[i]}", f"peaks for {what}, which no curve measures",
                      ", ".join(dict.fromkeys(probes)))
    impact = table.columns["impact"]
    if not np.all(impact == np.round(impact)):
        raise bad("impact", "must hold whole numbers")
    df = pd.DataFrame({"probe": labels, "impact": impact.astype(np.int64), "t": table.columns["t"],
                       "p": table.columns["p"]})
    for c in ("t_start", "t_end", "rise"):
        if c in table.columns:
            df[c] = table.columns[c]
    if "curve" in table.text:
        df["curve"] = table.text["curve"]
    for probe, g in df.groupby("probe", sort=False):
        if list(g["impact"]) != list(range(1, len(g) + 1)):
            raise bad("impact", f"impacts of {probe!r} are not numbered 1, 2, 3, ... in order")
        if np.any(np.diff(g["t"].to_numpy()) <= 0):
            raise bad("t", f"impacts of {probe!r} are not in time order")
    return df


def detect_source_peaks(src: ExperimentSource) -> pd.DataFrame:
    """Run the detector declared in [peaks] on its curve(s): the values a peaks file must hold."""
    from workbench.signals.peaks import detect_impact_peaks

    table = src.peak_settings
    if "curve" not in table:
        raise InputError(src.folder / SOURCE_FILE, "peaks.curve", "no curve to detect peaks from",
                         "the name of a curve of this source")
    names = peak_curve_names(table)
    frames = []
    for name in names:
        curve = src.curve(name)
        t, p = curve.signal()
        df = detect_impact_peaks(t, p, **detector_settings(table))
        df.insert(0, "probe", curve.probe)
        df["curve"] = curve.name
        df.attrs = {**df.attrs}
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    out.attrs = {"criteria": {n: f.attrs for n, f in zip(names, frames)}}
    return out


def compare_stored_peaks(src: ExperimentSource, *, t_tol: float = 1e-9, p_rel_tol: float = 1e-9) -> list[str]:
    """Problems between the stored peaks and a fresh detection ([] = they agree)."""
    if src.peaks is None:
        return ["no peaks file declared"]
    if "curve" not in src.peak_settings:
        return []  # given by the source, nothing to re-detect
    fresh = detect_source_peaks(src)
    stored = src.peaks
    problems = []
    if len(fresh) != len(stored):
        problems.append(f"{len(stored)} stored peaks, {len(fresh)} detected")
    for (_, a), (_, b) in zip(stored.iterrows(), fresh.iterrows()):
        if (a["probe"] != b["probe"] or a["impact"] != b["impact"] or abs(a["t"] - b["t"]) > t_tol
                or abs(a["p"] - b["p"]) > p_rel_tol * max(1.0, abs(b["p"]))):
            problems.append(f"stored {a['probe']} #{a['impact']} t = {a['t']:.6g} s p = {a['p']:.6g} Pa, "
                            f"detected {b['probe']} #{b['impact']} t = {b['t']:.6g} s p = {b['p']:.6g} Pa")
    return problems


def write_peaks(src: ExperimentSource, peaks: pd.DataFrame) -> Path:
    """Write the peaks file named in [peaks] (full precision, so a re-detection compares exactly)."""
    from workbench.files import atomic_write_text

    file = src.peaks_file or src.folder / "peaks.csv"
    cols = ["probe", "impact", "t", "p", "t_start", "t_end", "rise", "curve"]
    text = ("# impact peaks detected by workbench.compare.peaks.detect_impact_peaks with the [peaks] settings of "
            "source.toml;\n# t, t_start, t_end in s on the simulation time origin, p and rise (p - quiet level) "
            "in Pa. Regenerate: workbench experiment peaks FOLDER --write\n")
    text += peaks[cols].to_csv(index=False, float_format="%.10g", lineterminator="\n")
    atomic_write_text(file, text)
    return file


# --------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------


def summary_lines(src: ExperimentSource, indent: str = "  ") -> list[str]:
    import textwrap

    def field_line(label: str, value: str) -> list[str]:
        value = " ".join(str(value).split())
        return textwrap.wrap(f"{label}: {value}", width=110, initial_indent=indent,
                             subsequent_indent=indent + "    ")

    m = src.meta
    out = [f"experiment: {src.title}", f"{indent}folder: {src.folder}"]
    out += field_line("citation", src.citation)
    out += field_line("figure/table", m["figure"])
    out += field_line(f"how obtained ({m['obtained']})", m["how"])
    out += field_line("units in the files", ", ".join(
        f"{c.name}: t {c.units['t']}, p {c.units['p']}" for c in src.curves)
        + " (loaded as s and gauge Pa)")
    out += field_line("time origin", m["time_origin"])
    out += field_line("sampling", m.get("sampling", "not stated"))
    out += field_line("uncertainty", m.get("uncertainty", "not stated"))
    out += field_line("licence/permission", m["licence"])
    out.append(f"{indent}curves:")
    for c in src.curves:
        t0, t1 = c.time_range
        vals = c.data.drop(columns="t").to_numpy()
        out.append(f"{indent}  {c.name:28s} {c.kind:8s} probe {c.probe:8s} {len(c.data):5d} rows, "
                   f"t {t0:g} .. {t1:g} s, p {vals.min():.5g} .. {vals.max():.5g} Pa  [{c.file.name}]")
    if src.registers:
        out.append(f"{indent}registers (peaks of repeated experiments):")
        for reg in src.registers:
            out += register_summary_lines(reg, indent + "  ")
    if src.peaks is None:
        out.append(f"{indent}impact peaks: none stored")
    else:
        table = src.peak_settings
        origin = (f"detected from curve {table['curve']} by workbench.compare.peaks.detect_impact_peaks"
                  if "curve" in table else "given by the source")
        out += field_line(f"impact peaks ({table['file']}, {origin})", table["how"])
        for _, r in src.peaks.iterrows():
            out.append(f"{indent}  {r['probe']:8s} impact {int(r['impact'])}: t = {r['t']:.5f} s, p = {r['p']:.1f} Pa")
    return out
