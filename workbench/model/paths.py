"""Paths written in input files, kept inside their file's folder.

:func:`resolve_inside` turns a path written in a file into a path inside that file's folder (or a
data folder the user named explicitly: ``workbench --data-dir DIR`` or ``WORKBENCH_DATA_DIRS``); a
path that leaves them is refused before anything is read. The folders the user allowed are this
process's state (:func:`set_data_dirs`), passed on to the processes it starts through the
environment.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

from workbench.errors import InputError

from .toml_tables import shown, type_name

#: folder names the user allowed on the command line (workbench --data-dir) for this process
_data_dirs: list[Path] = []
DATA_DIRS_ENV = "WORKBENCH_DATA_DIRS"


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


