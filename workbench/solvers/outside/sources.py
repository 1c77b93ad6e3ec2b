"""Where outside solvers come from, for :mod:`workbench.solvers.registry`.

- **Description files** (the command adapter): the ones shipped in the package
  (``workbench/solvers/outside/descriptions/*.toml``: PySPH), every ``*.toml`` of the folders (or the files)
  named by ``WORKBENCH_SOLVER_DIRS`` (separated by ':'), by ``workbench --solver-dir DIR`` and by
  ``workbench run CASE --solver path/to/solver.toml``. The command line's folders and files are also
  put into ``WORKBENCH_SOLVER_DIRS`` of this process, so that worker processes it starts (Dask) see them.
- **Plugins**: every entry point of the group ``workbench.solvers`` of the installed distributions,
  each naming a :class:`~workbench.solvers.base.Solver` subclass (``my_pkg.solver:MySolver``).

A source that cannot be read (a bad description, a plugin that fails to import or is not a Solver
subclass) is one line of :func:`workbench.solvers.registry.load_errors` (``workbench doctor`` shows
it), never a crash; a solver whose ``requires`` modules are missing is listed as unavailable, with
how to install it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from workbench.errors import WorkbenchError

ENV_VAR = "WORKBENCH_SOLVER_DIRS"
ENTRY_POINT_GROUP = "workbench.solvers"
BUILTIN_DESCRIPTIONS = Path(__file__).resolve().parent / "descriptions"


@dataclass(frozen=True)
class Found:
    cls: type
    origin: str


def add_solver_paths(paths) -> None:
    """Folders or files of solver descriptions named on the command line (kept in the environment)."""
    current = [p for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]
    for p in paths or []:
        text = str(Path(p).expanduser().resolve())
        if text not in current:
            current.append(text)
    os.environ[ENV_VAR] = os.pathsep.join(current)


def description_paths() -> list[tuple[Path, str]]:
    """(description file, how it was named) in order: the package's own, then the environment's."""
    from .description import description_files

    out = [(p, "shipped with the workbench") for p in description_files(BUILTIN_DESCRIPTIONS)]
    for entry in [p for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]:
        path = Path(entry).expanduser()
        if path.is_dir():
            out += [(p, f"{ENV_VAR} folder {path}") for p in description_files(path)]
        else:
            out.append((path, f"{ENV_VAR} file"))
    seen, unique = set(), []
    for p, how in out:
        key = str(p.resolve()) if p.exists() else str(p)
        if key not in seen:
            seen.add(key)
            unique.append((p, how))
    return unique


def described_solvers() -> tuple[list[Found], dict[str, str], dict[str, str]]:
    """(solvers, {origin: load error}, {name: why unavailable and how to install}) of the description files."""
    from .adapter import solver_class
    from .description import load_description

    found, errors, unavailable = [], {}, {}
    for i, (path, how) in enumerate(description_paths()):
        origin = f"description {path}"
        if not path.is_file():
            errors[origin] = f"no such file ({how})"
            continue
        try:
            described = load_description(path)
        except WorkbenchError as err:
            errors[origin] = str(err)
            continue
        missing = described.missing_requirements()
        if missing:
            unavailable[described.name] = (f"needs the Python module(s) {', '.join(missing)}, not installed; "
                                           f"to install: {described.install or 'pip install ' + ' '.join(missing)}")
            continue
        found.append(Found(solver_class(described, i), origin))
    return found, errors, unavailable


def plugin_solvers() -> tuple[list[Found], dict[str, str]]:
    """(solvers, {origin: load error}) of the ``workbench.solvers`` entry points."""
    from importlib.metadata import entry_points

    from workbench.solvers.base import Solver

    found, errors = [], {}
    try:
        eps = list(entry_points(group=ENTRY_POINT_GROUP))
    except Exception as err:  # a broken distribution's metadata: one line, the rest still load
        return [], {f"entry points {ENTRY_POINT_GROUP}": f"{type(err).__name__}: {err}"}
    for ep in eps:
        dist = getattr(ep, "dist", None)
        who = f"{dist.metadata['Name']} {dist.version}" if dist is not None else "unknown distribution"
        origin = f"plugin {ep.name} = {ep.value} ({who})"
        try:
            obj = ep.load()
        except Exception as err:  # ImportError, SyntaxError, anything the plugin's import raises
            errors[origin] = f"could not be imported: {type(err).__name__}: {str(err)[:200]}"
            continue
        if not (isinstance(obj, type) and issubclass(obj, Solver) and obj.name):
            errors[origin] = f"is not a Solver subclass with a name (got {type(obj).__name__} {obj!r:.60})"
            continue
        found.append(Found(obj, origin))
    return found, errors
