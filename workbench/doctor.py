"""`workbench doctor` (what is installed) and `workbench install-openfoam`."""

from __future__ import annotations

import importlib
import os
import platform
import shutil
import subprocess
import sys

OPENFOAM_DIR = "/usr/share/openfoam"
OPENFOAM_BINARIES = ("blockMesh", "setFields", "interFoam", "decomposePar", "reconstructPar", "mpirun")
INSTALL_COMMAND = "apt-get install -y openfoam"
PYTHON_PACKAGES = ("numpy", "scipy", "numba", "pyamg", "pandas", "matplotlib", "meshio", "pyvista", "jinja2", "PIL")


def openfoam_env(extra: dict | None = None, cwd: str | os.PathLike | None = None) -> dict:
    """The environment every OpenFOAM command needs (Debian's build reads WM_PROJECT_DIR).

    PWD is set to the directory the command will run in (``cwd``, default the current one): OpenFOAM
    reads it, and prints a "PWD is invalid" warning into its output when it is missing or stale
    (tox does not pass PWD on), which would corrupt e.g. ``foamDictionary -value`` answers."""
    env = dict(os.environ)
    env["PWD"] = os.path.abspath(cwd) if cwd is not None else os.getcwd()
    env.setdefault("WM_PROJECT_DIR", OPENFOAM_DIR)
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
    if extra:
        env.update(extra)
    return env


def openfoam_version() -> str | None:
    """Debian package version of openfoam (e.g. '1912.200626-1+b1'), or None if not installed."""
    if shutil.which("dpkg-query"):
        r = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "openfoam"], capture_output=True, text=True)
        if r.returncode == 0 and r.stdout.strip():
            return r.stdout.strip()
    exe = shutil.which("interFoam")
    if exe:
        r = subprocess.run([exe, "-help"], capture_output=True, text=True, env=openfoam_env(), timeout=60)
        for line in r.stdout.splitlines():
            if line.startswith("Using:"):
                return line.split("Using:", 1)[1].strip()
    return None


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
    from .solver import solver_names
    lines.append(f"solvers: {', '.join(solver_names())}")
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
