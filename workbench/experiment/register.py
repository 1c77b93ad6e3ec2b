"""Impact registers: the peaks of one probe's impacts measured over many repetitions of one experiment.

An impact peak in sloshing is a random variable: the same lateral impact, repeated 102 times in
SPHERIC Test 10, scatters with coefficients of variation of 20-36 %. A *register* holds such a set of
repeated scalar measurements: one row per repetition, one column per impact (impact k of the probe,
in time order, numbered as the source's stored peaks or the comparison's reference impacts), each
value the largest pressure of that impact in that repetition.

It is declared in ``source.toml`` as a ``[[curve]]`` of ``kind = "register"`` (docs/experiment.md,
"Registers")::

    [[curve]]
    name = "sensor1_register"
    kind = "register"
    probe = "sensor1"
    file = "Water_4first_peak_lateral_impact_tto_0_85_H93_B1X.txt"   # kept byte for byte
    impacts = ["1st peak", "2nd peak", "3th peak", "4th peak"]       # column of impact 1, 2, ...
    units = { p = "mbar" }                                           # 1 mbar = 100 Pa
    delimiter = "tab"
    header_line = 2                                                  # line 1 is a title

The values come back in Pa. The comparison scores a run's peak against the register's empirical
distribution (:mod:`workbench.compare.register_scores`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.model.toml_tables import TomlTable, is_name, shown
from workbench.model.paths import file_kind, resolve_inside
from workbench.model.tables import read_numeric_csv

#: the keys of a register entry
REGISTER_KEYS = ("name", "file", "kind", "probe", "impacts", "units", "p_offset", "delimiter", "header_line",
                 "description", "sampling", "uncertainty")
DELIMITERS = {"comma": ",", "tab": "\t", "semicolon": ";"}
#: fewer repetitions than this cannot make a distribution worth a band
MIN_REPETITIONS = 3
#: the most impacts one register may list
MAX_IMPACTS = 64
#: below this many repetitions the 2.5 and 97.5 % points rest on the extreme values themselves
#: (linear interpolation between the two smallest or largest): the report says so
FEW_REPETITIONS = 40


@dataclass
class ImpactRegister:
    """Repeated measurements of the peaks of one probe's impacts, in Pa."""

    name: str
    probe: str
    file: Path
    units: dict
    #: CSV header of impact 1, 2, ...
    columns: list[str]
    #: values[k - 1]: the peaks of impact k over the repetitions (Pa), in file order
    values: list[np.ndarray]
    description: str = ""
    p_offset: float = 0.0
    #: 1 Pa per unit of the file (100 for mbar)
    pa_per_unit: float = 1.0
    lines: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def impacts(self) -> list[int]:
        return list(range(1, len(self.values) + 1))

    @property
    def n_repetitions(self) -> int:
        return int(len(self.values[0])) if self.values else 0

    def values_of(self, impact: int) -> np.ndarray | None:
        """The repeated peaks of impact ``impact`` (1-based), or None when the register has none."""
        return self.values[impact - 1] if 1 <= impact <= len(self.values) else None

    def conversion(self) -> str:
        """How the file's numbers become Pa, in words (shown by `experiment check` and the report)."""
        unit = self.units["p"]
        text = f"p [Pa] = {self.pa_per_unit:g} x value [{unit}]" if unit != "Pa" else "values in Pa as stored"
        return text + (f" + {self.p_offset:g} Pa" if self.p_offset else "")


def load_register(entry: TomlTable, folder: Path, units: dict, pressure_units: dict, max_p_offset: float,
                  placeholder: str) -> ImpactRegister:
    """One ``[[curve]] kind = "register"`` entry, checked like every curve (one-line errors)."""
    entry.allow(*REGISTER_KEYS)
    fname = entry.text("file", nonempty=True)
    file = resolve_inside(fname, folder, entry.source, entry.key("file"), "a table file in the source folder")
    if file_kind(file) != "file":
        raise entry.error("file", f"register file {fname!r} does not exist in {folder}",
                          "a table file in the source folder")
    entry.text("kind", choices=("register",))
    probe = entry.raw("probe")
    if entry.has("probes"):
        raise entry.error("probes", "a register holds one probe", f'{entry.prefix}probe = "NAME"')
    if not is_name(probe):
        raise entry.error("probe", "missing" if probe is None else f"{shown(probe)} is not a probe name",
                          "the name of a probe of the case")
    columns = entry.raw("impacts")
    if (not isinstance(columns, list) or not columns or len(columns) > MAX_IMPACTS
            or not all(isinstance(c, str) and c.strip() for c in columns)):
        raise entry.error("impacts", f"must list the column of each impact in order, got {shown(columns)}",
                          f'impacts = ["column of impact 1", "column of impact 2", ...] (1 to {MAX_IMPACTS})')
    columns = [c.strip() for c in columns]
    if len(set(columns)) != len(columns):
        raise entry.error("impacts", "a column is listed twice", "one column per impact")
    delimiter_name = entry.text("delimiter", "comma", choices=tuple(DELIMITERS))
    header_line = entry.integer("header_line", 1, minimum=1, maximum=1000,
                                allowed="the file line (1-based) of the header; the lines above it are a title")
    p_offset = entry.number("p_offset", 0.0, minimum=-max_p_offset, maximum=max_p_offset,
                            allowed=f"Pa, |p_offset| <= {max_p_offset:g}")
    description = entry.text("description", required=False, nonempty=True, placeholder=placeholder) or ""
    for k in ("sampling", "uncertainty"):
        entry.text(k, required=False, nonempty=True, placeholder=placeholder)
    name = entry.raw("name") if entry.has("name") else file.stem
    if not is_name(name):
        raise entry.error("name", f"{shown(name)} is not a usable curve name", 'name = "..." (letters, digits, _ - .)')
    entry.used.add("name")
    entry.finish()

    table = read_numeric_csv(file, columns, source=entry.source, key=entry.key("file"), min_rows=MIN_REPETITIONS,
                             delimiter=DELIMITERS[delimiter_name], header_line=header_line,
                             allowed=f"a table of at least {MIN_REPETITIONS} repetitions, one column per impact")
    scale = pressure_units[units["p"]]
    values = []
    for c in columns:
        p = table.columns[c] * scale + p_offset
        if not np.all(np.isfinite(p)):
            raise entry.error("units", f"{file.name}: column {c!r} overflows once converted to Pa",
                              "pressures that fit a double in Pa")
        values.append(p)
    return ImpactRegister(name, probe, file, dict(units), columns, values, description, p_offset, scale,
                          table.lines)


def summary_lines(reg: ImpactRegister, indent: str = "  ") -> list[str]:
    """What `workbench show` and `experiment check` print of a register: per impact n, median, band."""
    out = [f"{indent}{reg.name:28s} register probe {reg.probe:8s} {reg.n_repetitions:5d} repetitions of "
           f"{len(reg.values)} impacts  [{reg.file.name}; {reg.conversion()}]"]
    for k, v in zip(reg.impacts, reg.values):
        lo, q1, med, q3, hi = np.percentile(v, [2.5, 25, 50, 75, 97.5])
        out.append(f"{indent}    impact {k} ({reg.columns[k - 1]}): median {med:.0f} Pa, IQR {q1:.0f} .. {q3:.0f} Pa, "
                   f"central 95 % {lo:.0f} .. {hi:.0f} Pa, range {v.min():.0f} .. {v.max():.0f} Pa")
    if reg.n_repetitions < FEW_REPETITIONS:
        out.append(f"{indent}    ({reg.n_repetitions} repetitions: the 2.5 and 97.5 % points rest on the extreme "
                   "values themselves)")
    return out
