"""Run directories: writing, reading and keys.

A run directory holds

- ``probes.csv``: column ``t`` then one column per probe (named as in the case file), gauge
  pressure in Pa, sampled at the case's ``probe_interval``;
- ``probe_maxima.csv``: the same columns; row k holds each probe's largest pressure over the probe
  interval (t_{k-1}, t_k] as the solver computed it (every time step, endpoints included), so a
  spike that falls between two sample times is not lost: what an impact peak is measured on
  (docs/experiment.md, "What a probe measures");
- ``meta.json``: the run's recorded contract: case, solver, variant, ``overrides`` (what was asked
  for: ``--set`` and ``--resolution``), ``settings`` (every setting as resolved: defaults of the
  profile plus the overrides), ``resolution_requested`` (the spacing asked for, which keys the run)
  and ``resolution`` (the spacing the run had: a grid rounds it to whole cells), counts, steps, wall
  time, status (``running`` | ``complete`` | ``failed`` | ``interrupted``), error, package version,
  git commit. Readers use :class:`RunRecord`'s properties of these fields and never ask the solver
  again;
- ``snapshots/``: free surface (and fields) at the case's snapshot times;
- any further tables a solver records (e.g. ``area.csv``) and logs.

Every file is written under a temporary name and renamed, and a run is complete only when
``meta.json`` says so. Runs are built in a staging folder beside the final one and moved into place
when they end (see :mod:`workbench.runner`), so a complete run is never overwritten by a run that
later fails or is interrupted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd

from workbench import __version__
from workbench.files import atomic_write_csv, atomic_write_json, canonical_json
from workbench.model.case import Case

META = "meta.json"
PROBES = "probes.csv"
PROBE_MAXIMA = "probe_maxima.csv"
SNAPSHOTS = "snapshots"
#: the settings that make a run an ensemble member (workbench/solvers/base.py), not overrides of the profile
ENSEMBLE_MEMBER = "ensemble_member"
ENSEMBLE_SEED = "ensemble_seed"
ENSEMBLE_SETTINGS = frozenset({ENSEMBLE_MEMBER, ENSEMBLE_SEED})
STATUS_COMPLETE = "complete"

#: per-run tables a solver may record beside probes.csv (written with RunDirectory.write_table,
#: read back with the RunRecord methods below): file name -> what it holds
AREA_TABLE = "area.csv"
CENTRE_OF_MASS_TABLE = "centre_of_mass.csv"
RUN_TABLES = {
    AREA_TABLE: "t, area (m2), relative_change, correction_cumulative: the water area every step (level set)",
    CENTRE_OF_MASS_TABLE: "t, x_m, y_m: the fluid's centre of mass in the tank frame at the probe times (MPS)",
}


def default_runs_root() -> Path:
    return Path(os.environ.get("WORKBENCH_RUNS", "runs"))


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The workbench's git commit (with '+dirty' when the tree has changes), or None outside git."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        if sha.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10)
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def run_key(case: Case, solver: str, solver_version: str, settings: dict) -> str:
    """Identical case content + solver + settings + code version -> the same key."""
    blob = canonical_json({"case": case.fingerprint(), "solver": solver, "solver_version": solver_version,
                           "settings": settings, "package": __version__})
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


# --------------------------------------------------------------------------------------------
# probe sampling shared by all solvers
# --------------------------------------------------------------------------------------------


class ProbeSampler:
    """Resamples a solver's probe values onto the case's fixed sample times.

    A time-stepping solver calls :meth:`push` after every step with the time and the probe values;
    values at the sample times in between are interpolated linearly. A solver that produces a whole
    series at once (OpenFOAM) calls :meth:`push_series`. Samples are filled in time order, so after a
    failure the filled prefix is what the run had reached.
    """

    def __init__(self, sample_times: np.ndarray, names: Iterable[str]):
        self.times = np.asarray(sample_times, dtype=float)
        self.names = list(names)
        self.values = np.full((len(self.times), len(self.names)), np.nan)
        #: row k: the largest value over (t_{k-1}, t_k] of every value the solver produced, the
        #: interpolated ones at both ends included (row 0: the value at t_0)
        self.maxima = np.full((len(self.times), len(self.names)), np.nan)
        self.filled = 0
        self._last_t: float | None = None
        self._last_v: np.ndarray | None = None
        #: the largest value since the last filled sample time (that sample's value included)
        self._running_max: np.ndarray | None = None

    @property
    def next_time(self) -> float:
        return self.times[self.filled] if self.filled < len(self.times) else math.inf

    @property
    def done(self) -> bool:
        return self.filled >= len(self.times)

    def push(self, t: float, values) -> None:
        v = np.asarray(values, dtype=float).reshape(len(self.names))
        t = float(t)
        tol = 1e-9 * max(1.0, abs(t))
        if self._last_t is None:
            # the first value also stands for sample times just before it (t = 0 start)
            while self.filled < len(self.times) and self.times[self.filled] <= t + tol:
                self.values[self.filled] = v
                self.maxima[self.filled] = v
                self.filled += 1
            self._running_max = v.copy()
        else:
            t0, v0 = self._last_t, self._last_v
            span = t - t0
            while self.filled < len(self.times) and self.times[self.filled] <= t + tol:
                ts = self.times[self.filled]
                w = 1.0 if span <= 0 else min(max((ts - t0) / span, 0.0), 1.0)
                sample = (1.0 - w) * v0 + w * v
                self.values[self.filled] = sample
                # the interval (t_{k-1}, t_k]: every value pushed inside it and both ends
                self.maxima[self.filled] = np.fmax(self._running_max, sample)
                self._running_max = sample
                self.filled += 1
            if self.filled == 0 or t > self.times[self.filled - 1] + tol:
                self._running_max = np.fmax(self._running_max, v)
        self._last_t, self._last_v = t, v

    def push_series(self, t: np.ndarray, values: np.ndarray) -> None:
        """Resample a whole (t, values[n_t, n_probes]) series, linear in time, NaN outside it."""
        t = np.asarray(t, dtype=float)
        values = np.asarray(values, dtype=float).reshape(len(t), len(self.names))
        order = np.argsort(t, kind="stable")
        t, values = t[order], values[order]
        covered = (self.times >= t[0] - 1e-9) & (self.times <= t[-1] + 1e-9)
        for j in range(len(self.names)):
            self.values[covered, j] = np.interp(self.times[covered], t, values[:, j])
        self.maxima[covered] = interval_maxima(self.times[covered], self.values[covered], t, values)
        # filled = length of the covered prefix (a series that starts late fills nothing)
        self.filled = len(self.times) if covered.all() else int(np.argmax(~covered))

    def append_exact(self, values) -> None:
        """Values at the next sample times themselves (n_samples, n_probes), for solvers that hit them."""
        values = np.asarray(values, dtype=float).reshape(-1, len(self.names))
        n = len(values)
        if self.filled + n > len(self.times):
            raise ValueError("more samples than sample times")
        self.values[self.filled:self.filled + n] = values
        # a solver that hits the sample times computes nothing in between: its maxima are its samples
        self.maxima[self.filled:self.filled + n] = values
        self.filled += n

    def frame(self, only_filled: bool = True) -> pd.DataFrame:
        return self._frame(self.values, only_filled)

    def maxima_frame(self, only_filled: bool = True) -> pd.DataFrame:
        """Row k: each probe's largest value over the probe interval ending at t_k (``probe_maxima.csv``)."""
        return self._frame(self.maxima, only_filled)

    def _frame(self, table: np.ndarray, only_filled: bool) -> pd.DataFrame:
        n = self.filled if only_filled else len(self.times)
        df = pd.DataFrame(table[:n], columns=self.names)
        df.insert(0, "t", self.times[:n])
        return df


def interval_maxima(sample_times: np.ndarray, samples: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Row k: the largest of ``values`` (n_t, n_probes) at the times ``t`` in (t_{k-1}, t_k], and of
    the resampled ``samples`` at both ends (row 0: its sample): the per-interval maximum of a whole
    series, as :meth:`ProbeSampler.push` keeps it step by step."""
    n = len(sample_times)
    out = np.array(samples, dtype=float, copy=True).reshape(n, -1)
    if n == 0:
        return out
    out[1:] = np.fmax(out[1:], out[:-1])
    # the raw values strictly after t_{k-1} and up to t_k belong to row k
    row = np.searchsorted(sample_times, t, side="left")
    inside = (row >= 1) & (row < n)
    if inside.any():
        np.fmax.at(out, row[inside], np.asarray(values, dtype=float)[inside])
    return out


# --------------------------------------------------------------------------------------------
# writing a run
# --------------------------------------------------------------------------------------------


class RunDirectory:
    """The folder a solver writes one run into (the runner moves it into place at the end)."""

    def __init__(self, path: Path, case: Case):
        self.path = Path(path)
        self.case = case
        self.sampler = ProbeSampler(case.run.sample_times, case.probe_names)
        self.tables: dict[str, pd.DataFrame] = {}

    @property
    def snapshot_dir(self) -> Path:
        d = self.path / SNAPSHOTS
        d.mkdir(parents=True, exist_ok=True)
        return d

    def file(self, name: str) -> Path:
        return self.path / name

    def write_table(self, name: str, df: pd.DataFrame) -> None:
        """Write a per-run table (e.g. ``area.csv``) atomically; also kept for the meta summary."""
        self.tables[name] = df
        atomic_write_csv(self.path / name, df, float_format="%.9g")

    def write_probes(self) -> None:
        atomic_write_csv(self.path / PROBES, self.sampler.frame(), float_format="%.6f")
        atomic_write_csv(self.path / PROBE_MAXIMA, self.sampler.maxima_frame(), float_format="%.6f")

    def write_meta(self, meta: dict) -> None:
        atomic_write_json(self.path / META, meta)


# --------------------------------------------------------------------------------------------
# reading runs
# --------------------------------------------------------------------------------------------


class RunRecord:
    """A run directory as read back: meta, probes, snapshots."""

    def __init__(self, path: Path):
        self.path = Path(path)
        meta_file = self.path / META
        if not meta_file.is_file():
            raise FileNotFoundError(f"{self.path}: no {META}; not a run directory")
        self.meta: dict = json.loads(meta_file.read_text(encoding="utf-8"))

    @property
    def status(self) -> str:
        return self.meta.get("status", "unknown")

    @property
    def complete(self) -> bool:
        return self.status == STATUS_COMPLETE

    @property
    def solver(self) -> str:
        return self.meta.get("solver", "?")

    @property
    def case_name(self) -> str:
        return self.meta.get("case", {}).get("name", "?")

    # ---- the recorded contract of the run (meta.json) -------------------------------------------

    @property
    def settings(self) -> dict:
        """Every setting of the run, as resolved."""
        return dict(self.meta.get("settings") or {})

    @property
    def overrides(self) -> dict | None:
        """What was asked for beyond the profile's defaults (``--set``, ``--resolution``); None for a
        run recorded before meta.json kept them."""
        value = self.meta.get("overrides")
        return dict(value) if isinstance(value, dict) else None

    @property
    def uses_profile_settings(self) -> bool:
        """Whether the run used its profile's defaults: no override but an ensemble member's own
        (False when unknown: a run recorded before meta.json kept its overrides)."""
        asked = self.overrides
        return asked is not None and not set(asked) - ENSEMBLE_SETTINGS

    @property
    def resolution(self) -> float | None:
        """The spacing the run had (m): what the solver built, which may differ from the one asked for."""
        value = self.meta.get("resolution")
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None

    @property
    def requested_resolution(self) -> float | None:
        """The spacing asked for (m; the run's key follows it)."""
        value = self.meta.get("resolution_requested", self.settings.get("resolution"))
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None

    def probes(self) -> pd.DataFrame:
        """probes.csv as a DataFrame: column t then one column per probe (gauge Pa)."""
        return pd.read_csv(self.path / PROBES)

    def probe_maxima(self) -> pd.DataFrame | None:
        """probe_maxima.csv (each probe's largest pressure over every probe interval), or None for a
        run that has none (a run written before the workbench recorded them, an outside program's)."""
        file = self.path / PROBE_MAXIMA
        return pd.read_csv(file) if file.is_file() else None

    def table(self, name: str) -> pd.DataFrame:
        return pd.read_csv(self.path / name)

    def has_table(self, name: str) -> bool:
        return (self.path / name).is_file()

    def centre_of_mass(self) -> pd.DataFrame | None:
        """t, x_m, y_m of the fluid's centre of mass, or None where the solver does not record it."""
        return self.table(CENTRE_OF_MASS_TABLE) if self.has_table(CENTRE_OF_MASS_TABLE) else None

    def water_amount_change(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(t, relative change of the water area) where the solver records it (``area.csv``), else None."""
        if not self.has_table(AREA_TABLE):
            return None
        df = self.table(AREA_TABLE)
        if not len(df):
            return None
        area = df["area"].to_numpy(dtype=float)
        return df["t"].to_numpy(dtype=float), area / area[0] - 1.0

    def snapshot_files(self, pattern: str = "*") -> list[Path]:
        d = self.path / SNAPSHOTS
        return sorted(d.glob(pattern)) if d.is_dir() else []

    def __repr__(self) -> str:
        return f"RunRecord({self.path}, {self.solver}, {self.status})"


def is_complete(path: Path) -> bool:
    try:
        return RunRecord(path).complete
    except (FileNotFoundError, json.JSONDecodeError):
        return False


def load_run(path: str | Path) -> RunRecord:
    return RunRecord(Path(path))


def find_runs(root: str | Path | None = None, case: str | None = None, solver: str | None = None,
              complete_only: bool = True) -> list[RunRecord]:
    """All run directories under ``root`` (default: the run root), newest first."""
    root = Path(root) if root is not None else default_runs_root()
    out = []
    for meta in root.glob(f"*/*/{META}"):
        if meta.parent.name.startswith("."):
            continue
        try:
            rec = RunRecord(meta.parent)
        except (FileNotFoundError, json.JSONDecodeError):
            continue
        if complete_only and not rec.complete:
            continue
        if case is not None and rec.case_name != case:
            continue
        if solver is not None and rec.solver != solver:
            continue
        out.append(rec)
    out.sort(key=lambda r: r.meta.get("finished", ""), reverse=True)
    return out


def format_resolution(value) -> str:
    """A spacing in m as every table, key and record shows it (six significant digits; "" when unknown)."""
    if value is None or value == "" or isinstance(value, bool):
        return ""
    try:
        return f"{float(value):.6g}"
    except (TypeError, ValueError):
        return str(value)


def format_counts(counts) -> str:
    """A run's counts as 'fluid particles 990, wall particles 300' (not a Python dict): the report's
    runs table and ``workbench bench``."""
    if not counts:
        return "-"
    if isinstance(counts, dict):
        return ", ".join(f"{str(k).replace('_', ' ')} {v:,}" if isinstance(v, int) else f"{str(k).replace('_', ' ')} {v}"
                         for k, v in counts.items())
    return str(counts)
