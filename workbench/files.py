"""Writing files so that a reader never sees half of one, and the canonical JSON that run keys hash.

Every file of a run directory, a report or a baseline is written under a temporary name in its own
folder and renamed into place (``os.replace`` is atomic on one file system).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(o: Any):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


def atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def atomic_write_csv(path: Path, df: pd.DataFrame, float_format: str = "%.6g") -> None:
    atomic_write_text(path, df.to_csv(index=False, float_format=float_format, lineterminator="\n"))


def records_dir() -> Path:
    """Where the project's records live (``history/`` with the run costs and the metrics history,
    ``baselines/``): ``$WORKBENCH_RECORDS``, else the ``reports/`` folder of the checkout the package
    runs from (so ``validate`` finds the recorded costs from any working directory), else
    ``./reports`` (an installed package outside a checkout)."""
    env = os.environ.get("WORKBENCH_RECORDS")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parent.parent
    if (checkout / "pyproject.toml").is_file() and (checkout / "reports").is_dir():
        return checkout / "reports"
    return Path("reports")


def sha256_of(file: Path) -> str:
    """The file's SHA-256, read in 1 MiB blocks (a large raw record is never held whole)."""
    import hashlib

    h = hashlib.sha256()
    with open(file, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
