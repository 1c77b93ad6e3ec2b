"""The one small interface every solver implements.

A solver reads a :class:`~workbench.model.case.Case` and a dict of settings, and writes into a
:class:`~workbench.rundir.directory.RunDirectory`. The runner calls, in this order:

    solver.check_case(case)                                  # can this solver run the case at all?
    settings = solver.resolve_settings(case, overrides, profile)   # defaults + overrides, checked
    ... staging folder created, meta.json written ...
    result = solver.run(case, settings, run_dir, progress)

A solver's settings are declared once, in its class attribute ``settings``, a
:class:`~workbench.solvers.settings.SettingTable` (type, default per profile, bounds or choices, unit,
help of each). ``resolve_settings`` takes the table's defaults, applies the overrides (named and
typed by the table), checks each against its bounds or choices, then calls
:meth:`Solver.check_settings` for what the table cannot say (one setting against another, against
the tank), so a bad ``--set`` is refused before anything is written (one line, exit status 2), and
ends with the size limit every solver states the same way: ``max_elements`` (a class attribute)
against :meth:`Solver.element_count` (cells, particles or modes of this case with these settings).
A run beyond it is refused with "N cells at resolution R m exceeds this solver's limit of M
(allowed: resolution >= R_min m for this tank)".

``run`` pushes probe values into ``run_dir.sampler`` as it goes (so a failed run keeps what it
reached), writes snapshots under ``run_dir.snapshot_dir`` and returns a :class:`SolverResult` with
counts and statistics for ``meta.json``. It raises :class:`~workbench.errors.SolverFailure` when the
run cannot finish. It never reads the CLI, and never writes meta.json or probes.csv itself.

Each solver class also states its place in the workbench (``plan_order``, ``report_order``,
``reference_rank``, ``colour``): :mod:`workbench.solvers.registry` builds the one table of solvers
from these attributes, so the validation plan, the report's order and the reference choice are
never kept as separate lists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from workbench.model.case import Case
from workbench.errors import InputError
from workbench.model.toml_tables import ceil_significant, shown
from workbench.rundir.directory import ENSEMBLE_MEMBER, ENSEMBLE_SEED
from workbench.solvers.settings import SettingTable

PROFILES = ("default", "quick")
#: a run's ``details.initial_water`` (the water it starts with against the case's, ``error_pct``) is
#: off beyond this: the solver says so as it starts and the report's table of runs marks it
INITIAL_WATER_TOLERANCE_PCT = 2.0


@dataclass
class SolverResult:
    steps: int
    counts: dict[str, int] = field(default_factory=dict)
    resolution: float | None = None
    details: dict[str, Any] = field(default_factory=dict)


class Solver:
    """Base class: subclasses set the class attributes and implement ``default_settings`` and ``run``."""

    name: str = ""
    variant: str | None = None
    #: bump when the numerics change so that old runs are not reused
    version: str = "1"
    description: str = ""
    #: every setting of this solver, declared once (workbench/solvers/settings.py)
    settings: SettingTable = SettingTable()
    #: runs numba-parallel loops (the runner sets their thread count: workbench/solvers/threads.py)
    uses_threads: bool = False

    # ---- its place in the workbench (read by workbench.solvers.registry) ----------------------
    #: position in the validation plan (`workbench validate` runs the solvers in this order);
    #: None = not part of the plan
    plan_order: int | None = None
    #: position in the report's tables and figures
    report_order: int = 100
    #: when a case has no experiment, the present solver with the lowest rank is the reference;
    #: None = never the reference
    reference_rank: int | None = None
    #: colour and line style of its curves in the report (matplotlib names)
    colour: str = "tab:purple"
    line_style: str = "-"

    # ---- its size limit (checked by resolve_settings, before anything is written) -------------
    #: the most elements (cells, particles, modes) a run may have: what the machine holds and a
    #: sloshing run needs (README, "Solver limits"); None = no limit
    max_elements: int | None = None
    #: what :meth:`element_count` counts, for the message: "cells", "particles", "modes"
    element_name: str = "cells"
    #: the setting the count follows: "resolution" (finer = more) or an integer setting (larger = more)
    element_setting: str = "resolution"

    # ---- ensemble members (workbench ensemble, validate --ensemble N) ----------------------------
    #: what an ensemble member's perturbation is, in words (None: this solver runs no members);
    #: :meth:`perturbation` states it with the numbers of a run
    ensemble_perturbation: str | None = None
    #: whether a difference in the last bit of the initial state (another machine, another compiler)
    #: grows into a different result: a particle method whose initial lattice rearranges. One run of a
    #: chaotic solver cannot decide a verification check near its bound (:mod:`workbench.verification`)
    chaotic: bool = False

    def perturbation(self, case: Case, settings: dict[str, Any]) -> str:
        """The perturbation of this run in words with its numbers (meta.json ``ensemble``)."""
        return self.ensemble_perturbation or ""

    def default_settings(self, case: Case, profile: str = "default") -> dict[str, Any]:
        """The declared defaults of every setting for this case and profile."""
        return self.settings.defaults(case, profile)

    def check_case(self, case: Case) -> None:
        """Raise InputError if this solver cannot run the case (called before any file is written)."""

    def check_settings(self, case: Case, settings: dict[str, Any]) -> None:
        """Raise InputError naming the setting and its allowed values if ``settings`` cannot be run.

        Called by :meth:`resolve_settings`, i.e. before a staging folder exists, after every setting
        was checked against its declaration (type, bounds, choices): only what relates settings to
        each other or to the case is left here. The message's key is ``--set <name>`` (or
        ``--resolution``)."""

    def element_count(self, case: Case, settings: dict[str, Any]) -> int:
        """How many cells/particles/modes a run of ``case`` with (checked) ``settings`` has.

        Compared with ``max_elements`` by :meth:`resolve_settings`; use :func:`saturating_count` so
        that an absurdly fine resolution gives a huge count, not an overflow."""
        return 0

    def run(self, case: Case, settings: dict[str, Any], run_dir, progress) -> SolverResult:
        raise NotImplementedError

    def prepare(self, case: Case, settings: dict[str, Any]) -> None:
        """Work a process does once before its first run of this solver, outside the run's clock
        (the runner records its time as ``startup_s`` in meta.json, next to ``wall_time_s``): e.g.
        loading the compiled (numba) kernels from their on-disk cache. Default: nothing."""

    def bench_settings(self, case: Case) -> list[tuple[str, dict[str, Any]]]:
        """Labelled setting overrides that ``workbench bench`` measures (default: one, as is)."""
        return [("default", {})]

    # ---- shared settings handling -------------------------------------------------------------

    def resolve_settings(self, case: Case, overrides: dict[str, Any] | None = None,
                         profile: str = "default") -> dict[str, Any]:
        """Defaults for the case and profile, updated by ``overrides`` (checked by name and type)."""
        if profile not in PROFILES:
            raise InputError(None, "--profile", f"unknown profile {profile!r}", " | ".join(PROFILES))
        overrides = dict(overrides or {})
        member = self._ensemble_settings(overrides)
        settings = self.settings.apply(self.default_settings(case, profile), overrides, self.name)
        self.settings.check(settings)
        res = settings.get("resolution")
        if res is not None and not (isinstance(res, (int, float)) and 0 < res < min(case.tank.length, case.tank.height)):
            raise InputError(None, "--resolution", f"{res!r} m is not a usable spacing for this tank",
                             f"0 < resolution < {min(case.tank.length, case.tank.height):g} m")
        self.check_settings(case, settings)
        self.check_size(case, settings)
        settings.update(member)
        return settings

    def _ensemble_settings(self, overrides: dict[str, Any]) -> dict[str, Any]:
        """Take ``ensemble_member`` and ``ensemble_seed`` out of ``overrides``: {} for the ordinary run
        (member 0, unperturbed: its key is the plan's own), else both (the seed defaults to the member
        index), so each member is a run of its own key."""
        member = overrides.pop(MEMBER, 0)
        seed = overrides.pop(SEED, None)
        for key, value in ((MEMBER, member), (SEED, seed)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or not 0 <= value < 2**31):
                raise InputError(None, f"--set {key}", f"must be an integer, got {shown(value)}",
                                 "0 <= value < 2^31")
        if member == 0:
            if seed is not None:
                raise InputError(None, f"--set {SEED}", "member 0 is the unperturbed run and takes no seed",
                                 f"{MEMBER} >= 1 with {SEED}")
            return {}
        if self.ensemble_perturbation is None:
            raise InputError(None, f"--set {MEMBER}", f"solver {self.name} defines no ensemble perturbation",
                             "a solver that defines one (workbench ensemble --help)")
        return {MEMBER: member, SEED: member if seed is None else seed}

    def check_size(self, case: Case, settings: dict[str, Any]) -> None:
        """Refuse a run with more elements than ``max_elements``, saying which setting is allowed."""
        limit = self.max_elements
        if limit is None:
            return
        count = self.element_count(case, settings)
        if count <= limit:
            return
        key = self.element_setting
        value = settings[key]
        counted = f"{count:,}" if count < _HUGE else "more than 10^15"
        if key == "resolution":
            coarsest = min(case.tank.length, case.tank.height)
            finest = _finest_resolution(lambda r: self.element_count(case, {**settings, key: r}), limit,
                                        value, coarsest)
            allowed = (f"resolution >= {finest:.3g} m for this tank" if finest is not None else
                       f"no resolution below {coarsest:g} m keeps it within the limit with the other settings as given")
            raise InputError(None, "--resolution", f"{counted} {self.element_name} at resolution {value:g} m "
                             f"exceeds this solver's limit of {limit:,}", allowed)
        largest = _largest_setting(lambda n: self.element_count(case, {**settings, key: n}), limit, value)
        raise InputError(None, f"--set {key}", f"{counted} {self.element_name} at {key} = {value} exceeds this "
                         f"solver's limit of {limit:,}", f"{key} <= {largest}")


#: the settings of an ensemble member (absent from the ordinary run's settings)
MEMBER = ENSEMBLE_MEMBER
SEED = ENSEMBLE_SEED


def ensemble_member(settings: dict[str, Any]) -> tuple[int, int | None]:
    """(member index, seed) of a run's settings: (0, None) for the ordinary, unperturbed run."""
    return int(settings.get(MEMBER, 0)), (int(settings[SEED]) if SEED in settings else None)


_HUGE = 10**15


def saturating_count(x: float) -> int:
    """A count from a float estimate: rounded, and capped (at 10^15) instead of overflowing."""
    if not x < _HUGE:  # also NaN
        return _HUGE
    return int(round(max(x, 0.0)))


def _finest_resolution(count, limit: int, refused: float, coarsest: float) -> float | None:
    """The smallest resolution in (refused, coarsest) whose count is within the limit, rounded up to
    three significant digits (None when even the coarsest one is over it); bisection in log space."""
    if count(coarsest) > limit:
        return None
    lo, hi = math.log(refused), math.log(coarsest)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if count(math.exp(mid)) > limit:
            lo = mid
        else:
            hi = mid
    finest = ceil_significant(math.exp(hi))
    while count(finest) > limit:  # the rounded value must itself pass (counts step with rounding)
        finest = ceil_significant(finest * 1.001)
    return finest


def _largest_setting(count, limit: int, refused: int) -> int:
    """The largest integer setting in [0, refused) whose count is within the limit (bisection)."""
    lo, hi = 0, int(refused)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if count(mid) > limit:
            hi = mid
        else:
            lo = mid
    return lo
