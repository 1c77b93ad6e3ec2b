"""The table of solvers, built from the solver classes themselves.

Every package under ``workbench/solvers/`` with a ``solver.py`` is imported once, and every
:class:`~workbench.solvers.base.Solver` subclass it defines with a ``name`` is a solver of the
workbench. Its class attributes give its row of the table: the name, the class, its place in the
validation plan (``plan_order``), in the report (``report_order``), its rank as the reference of a
case without experiment (``reference_rank``) and its colour. Adding a solver is adding a class; no
list elsewhere names it (Dedalus builds its timestepper registry from the code the same way).

Outside solvers join the same table (:mod:`workbench.solvers.outside.sources`): a program described in a
TOML file (the command adapter) and the ``workbench.solvers`` entry points of installed packages
(plugins). Each row says where it came from (``origin``); a source that cannot be loaded is one line
of :func:`load_errors`, and a described solver whose Python modules are missing is in
:func:`unavailable_solvers` with how to install it, not in the table.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
from dataclasses import dataclass
from functools import lru_cache

import workbench.solvers as _package
from workbench.errors import InputError, WorkbenchError

from .base import Solver


@dataclass(frozen=True)
class SolverEntry:
    name: str
    cls: type[Solver]
    plan_order: int | None
    report_order: int
    reference_rank: int | None
    colour: str
    line_style: str
    description: str
    #: "built-in", "description <file>" or "plugin <entry point> (<distribution>)"
    origin: str = "built-in"


def _subclasses(cls: type) -> list[type]:
    out = []
    for sub in cls.__subclasses__():
        out.append(sub)
        out.extend(_subclasses(sub))
    return out


@lru_cache(maxsize=1)
def _discover() -> tuple[dict[str, SolverEntry], dict[str, str], dict[str, str]]:
    """(name -> entry, source -> load error, name -> why unavailable) over the solver packages and the
    outside solvers."""
    failed: dict[str, str] = {}
    for info in pkgutil.iter_modules(_package.__path__):
        if not info.ispkg:
            continue
        module = f"{_package.__name__}.{info.name}.solver"
        if importlib.util.find_spec(module) is None:
            continue
        try:
            importlib.import_module(module)
        except ImportError as err:  # a missing optional dependency: the others still work
            failed[info.name] = str(err)
    entries = {}
    for cls in _subclasses(Solver):
        if not cls.name or not cls.__module__.startswith(_package.__name__ + ".") or hasattr(cls, "described"):
            continue  # abstract helpers, test doubles defined outside the package, outside programs (added below)
        if cls.name in entries:
            raise WorkbenchError(f"two solver classes are named {cls.name!r}: {entries[cls.name].cls} and {cls}")
        entries[cls.name] = SolverEntry(cls.name, cls, cls.plan_order, cls.report_order, cls.reference_rank,
                                        cls.colour, cls.line_style, cls.description)
    unavailable = _add_outside(entries, failed)
    ordered = dict(sorted(entries.items(), key=lambda kv: (kv[1].report_order, kv[0])))
    return ordered, failed, unavailable


def _add_outside(entries: dict[str, SolverEntry], failed: dict[str, str]) -> dict[str, str]:
    """Add the described solvers and the plugins to ``entries`` (a name already taken is a load error)."""
    from workbench.solvers.outside.sources import described_solvers, plugin_solvers

    described, errors, unavailable = described_solvers()
    plugins, plugin_errors = plugin_solvers()
    failed.update(errors)
    failed.update(plugin_errors)
    for found in described + plugins:
        cls = found.cls
        if cls.name in entries:
            failed[found.origin] = f"solver name {cls.name!r} is taken by {entries[cls.name].origin}"
            continue
        entries[cls.name] = SolverEntry(cls.name, cls, cls.plan_order, cls.report_order, cls.reference_rank,
                                        cls.colour, cls.line_style, cls.description, found.origin)
    return {k: v for k, v in unavailable.items() if k not in entries}


def refresh() -> None:
    """Build the table again (after solver description folders or files were added)."""
    _discover.cache_clear()


def use_solver_files(paths) -> None:
    """Solver description folders or files named on the command line join the table."""
    from workbench.solvers.outside.sources import add_solver_paths

    add_solver_paths(paths)
    refresh()


def solver_name_of(text: str) -> str:
    """A solver name, or the path of a solver description file (``--solver path/to/solver.toml``):
    the file joins the table and its solver's name is returned."""
    if not text.endswith(".toml"):
        return text
    from workbench.solvers.outside.description import load_description

    described = load_description(text)  # a bad file: its one-line error
    use_solver_files([text])
    return described.name


def solver_table() -> dict[str, SolverEntry]:
    """Every solver, in report order."""
    return dict(_discover()[0])


def solver_names() -> list[str]:
    return list(_discover()[0])


def load_errors() -> dict[str, str]:
    """Solver packages, description files and plugins that could not be loaded, with the reason
    (``workbench doctor`` shows them)."""
    return dict(_discover()[1])


def unavailable_solvers() -> dict[str, str]:
    """Described solvers whose Python modules are missing: name -> what is missing and how to install it."""
    return dict(_discover()[2])


def get_solver(name: str) -> Solver:
    if name.endswith(".toml"):
        name = solver_name_of(name)
    entries, failed, unavailable = _discover()
    if name in unavailable:
        raise InputError(None, "--solver", f"solver {name} {unavailable[name]}")
    if name not in entries:
        hint = f"; could not load: {', '.join(f'{k} ({v})' for k, v in failed.items())}" if failed else ""
        raise InputError(None, "--solver", f"unknown solver {name!r}{hint}", ", ".join(entries))
    return entries[name].cls()


def plan_solvers() -> list[str]:
    """The solvers of the validation plan, in plan order."""
    entries = _discover()[0]
    return [e.name for e in sorted((e for e in entries.values() if e.plan_order is not None),
                                   key=lambda e: e.plan_order)]


def reference_order() -> list[str]:
    """Solvers that may stand as the reference of a case without experiment, first choice first."""
    entries = _discover()[0]
    return [e.name for e in sorted((e for e in entries.values() if e.reference_rank is not None),
                                   key=lambda e: e.reference_rank)]


def report_rank(name: str) -> int:
    """Sort key of a solver name in the report (unknown names last)."""
    entries = _discover()[0]
    return entries[name].report_order if name in entries else 10_000


def colour_of(name: str) -> tuple[str, str]:
    """(colour, line style) of a solver's curves; the experiment is black."""
    if name == "experiment":
        return "black", "-"
    entries = _discover()[0]
    e = entries.get(name)
    return (e.colour, e.line_style) if e else ("tab:purple", "-")


def ensemble_solvers() -> list[str]:
    """The solvers that define an ensemble perturbation (``Solver.ensemble_perturbation``)."""
    return [name for name in solver_names() if get_solver(name).ensemble_perturbation is not None]
