"""`workbench doctor` (what is installed) and `workbench install-openfoam`."""

from __future__ import annotations

import importlib
import os
import platform
import shutil
import subprocess
import sys

from workbench.solvers.foam.environment import (INSTALL_COMMAND, OPENFOAM_BINARIES, OPENFOAM_DIR, openfoam_env,
                                               openfoam_version)

PYTHON_PACKAGES = ("numpy", "scipy", "numba", "pyamg", "pandas", "matplotlib", "meshio", "pyvista", "jinja2", "PIL")


def report() -> tuple[str, bool]:
    lines = [f"workbench {__import__('workbench').__version__} on Python {platform.python_version()} "
             f"({platform.machine()}, {os.cpu_count()} CPUs)"]
    ok = True
    for name in PYTHON_PACKAGES:
        try:
            mod = importlib.import_module(name)
            lines.append(f"  {name:12s} {getattr(mod, '__version__', 'installed')}")
        except ImportError:
            ok = False
            lines.append(f"  {name:12s} MISSING (pip install -e .)")
    try:
        import numba
        lines.append(f"  numba threads: {numba.config.NUMBA_NUM_THREADS} (layer: {numba.config.THREADING_LAYER}), "
                     f"cache dir: {numba.config.CACHE_DIR or '__pycache__ beside the sources'}")
    except ImportError:
        pass
    lines.append("OpenFOAM:")
    missing = []
    for b in OPENFOAM_BINARIES:
        path = shutil.which(b)
        lines.append(f"  {b:15s} {path or 'MISSING'}")
        if not path:
            missing.append(b)
    version = openfoam_version()
    lines.append(f"  version: {version or 'not installed'}; WM_PROJECT_DIR={openfoam_env()['WM_PROJECT_DIR']}"
                 f" ({'present' if os.path.isdir(OPENFOAM_DIR) else 'missing'})")
    if missing:
        ok = False
        lines.append(f"  to install: {INSTALL_COMMAND}   (or: workbench install-openfoam)")
    from workbench.solvers.registry import load_errors, solver_table, unavailable_solvers

    lines.append("solvers: (report order; * = in the validation plan)")
    for name, entry in solver_table().items():
        lines.append(f"  {name:16s}{'*' if entry.plan_order is not None else ' '} {entry.description[:90]}")
        if entry.origin != "built-in":
            lines.append(f"  {'':17s} from {entry.origin}")
    for name, why in unavailable_solvers().items():
        lines.append(f"  {name:16s}  not available: {why}")
    for source, err in load_errors().items():
        ok = False
        what = source if " " in source else f"solver package {source}"
        lines.append(f"  {what} could not be loaded: {err}")
    return "\n".join(lines), ok


def install_openfoam(dry_run: bool = False) -> int:
    if shutil.which("interFoam") and shutil.which("blockMesh"):
        print(f"OpenFOAM already installed ({openfoam_version()})")
        return 0
    is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    if not is_root or dry_run:
        print(f"OpenFOAM (Debian's package) is not installed. As root run:\n  apt-get update && {INSTALL_COMMAND}")
        return 0 if dry_run else 1
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    print("installing Debian's openfoam: apt-get update && apt-get install -y openfoam", file=sys.stderr)
    for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", "openfoam"]):
        r = subprocess.run(cmd, env=env)
        if r.returncode != 0:
            print(f"workbench: error: {' '.join(cmd)} failed with exit code {r.returncode}", file=sys.stderr)
            return r.returncode
    print(f"OpenFOAM installed ({openfoam_version()})")
    return 0
