"""Shared test set-up.

Markers:
- ``validate``: long physics runs (minutes each) that belong to `tox -e physics`; skipped unless
  WORKBENCH_VALIDATE=1 (tox's physics env sets it) or ``-m validate`` is given.
- ``openfoam``: needs Debian's OpenFOAM; skipped when interFoam is missing, except where
  WORKBENCH_REQUIRE_OPENFOAM=1 (CI), where a missing OpenFOAM stops the session.

Helpers shared by several test modules (synthetic solvers, cases built in memory) are in
tests/helpers.py, imported as ``from helpers import ...``; the fixtures here are those that need a
test's folder.

Hypothesis profiles (the input fuzzers, tests/test_input_fuzz.py): ``default`` keeps the fuzzers
within about a minute of the suite; ``pytest --hypothesis-profile=thorough`` runs 20 times as many
examples. Failing examples are kept in a database under the system's temporary folder (not in the
worktree), so a re-run tries them first.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from hypothesis.database import DirectoryBasedExampleDatabase

_FUZZ_DATABASE = DirectoryBasedExampleDatabase(Path(tempfile.gettempdir()) / "workbench-hypothesis")
_FUZZ_COMMON = dict(deadline=None, database=_FUZZ_DATABASE, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("default", max_examples=400, **_FUZZ_COMMON)
settings.register_profile("thorough", max_examples=8000, **_FUZZ_COMMON)
settings.load_profile("default")

# `workbench validate` and `workbench ensemble` take their --jobs default from $WORKBENCH_JOBS: the
# tests' plans run in the command's own process (the default) whatever the developer's shell says,
# unless a test asks for workers (--jobs N / auto)
os.environ["WORKBENCH_JOBS"] = "1"


def pytest_collection_modifyitems(config, items):
    markexpr = config.getoption("-m") or ""
    run_validate = os.environ.get("WORKBENCH_VALIDATE") == "1" or "validate" in markexpr
    have_foam = shutil.which("interFoam") is not None
    require_foam = os.environ.get("WORKBENCH_REQUIRE_OPENFOAM") == "1"
    skip_validate = pytest.mark.skip(reason="long run: part of `tox -e physics` (WORKBENCH_VALIDATE=1)")
    for item in items:
        if "validate" in item.keywords and not run_validate:
            item.add_marker(skip_validate)
        if "openfoam" in item.keywords and not have_foam:
            if require_foam:
                pytest.exit("WORKBENCH_REQUIRE_OPENFOAM=1 but interFoam is not on the PATH "
                            "(apt-get install -y openfoam)", returncode=3)
            item.add_marker(pytest.mark.skip(reason="Debian's OpenFOAM is not installed (workbench install-openfoam)"))


@pytest.fixture
def runs_root(tmp_path):
    return tmp_path / "runs"


@pytest.fixture(autouse=True)
def _records_in_the_test_folder(tmp_path, monkeypatch):
    """A command a test starts in a subprocess keeps its records (run costs, metrics history,
    baselines: workbench.files.records_dir) in the test's own folder, never in the checkout's
    reports/ (the package finds those from any working directory)."""
    monkeypatch.setenv("WORKBENCH_RECORDS", str(tmp_path / "reports"))


#: a small tank at rest with one wall probe and an experiment source folder beside it: the case of
#: the planted known-answer comparisons (tests/test_compare.py, tests/test_register.py)
PLANTED_TANK = '''
name = "{name}"
description = "a tank with a planted known-answer experiment"
gravity = 9.81
[tank]
length = 0.8
height = 0.4
[fluid]
density = 1000.0
kinematic_viscosity = 1.0e-6
[water]
depth = 0.1
[motion]
type = "none"
[[probes]]
name = "P1"
x = 0.0
y = 0.2
[run]
end_time = 5.0
probe_interval = 0.001
[experiment]
source = "{source}"
'''


@pytest.fixture
def planted_case_file(tmp_path):
    """``make(name, source)``: writes the planted tank's case file into the test's folder (its
    experiment source folder ``source`` beside it) and returns its path."""

    def make(name: str = "planted", source: str = "planted_source") -> Path:
        path = tmp_path / f"{name}.toml"
        path.write_text(PLANTED_TANK.format(name=name, source=source))
        return path

    return make


@pytest.fixture(scope="session")
def short_case():
    """``make(folder, name, end_time, source="case1")``: a built-in case shortened to ``end_time`` (its
    snapshot at the end), renamed and written as ``folder/<name>.toml``; returns the path. Session
    scoped, so that module fixtures may use it too."""
    root = Path(__file__).resolve().parents[1] / "workbench" / "cases"

    def make(folder: Path, name: str, end_time: float, source: str = "case1") -> Path:
        text = (root / f"{source}.toml").read_text()
        text = (text.replace(f'name = "{source}"', f'name = "{name}"')
                .replace("end_time = 10.0", f"end_time = {end_time}")
                .replace("snapshot_times = [4.0, 4.5, 5.0, 5.5, 6.0]", f"snapshot_times = [{end_time}]"))
        assert f'name = "{name}"' in text and f"end_time = {end_time}" in text
        path = Path(folder) / f"{name}.toml"
        path.write_text(text)
        return path

    return make
