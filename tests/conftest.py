"""Shared test set-up.

Markers:
- ``validate``: long physics runs that belong to `tox -e validate`; skipped unless
  WORKBENCH_VALIDATE=1 (tox's validate env sets it) or ``-m validate`` is given.
- ``openfoam``: needs Debian's OpenFOAM; skipped when interFoam is missing, except where
  WORKBENCH_REQUIRE_OPENFOAM=1 (CI), where a missing OpenFOAM stops the session.
"""

from __future__ import annotations

import os
import shutil

import pytest


def pytest_collection_modifyitems(config, items):
    markexpr = config.getoption("-m") or ""
    run_validate = os.environ.get("WORKBENCH_VALIDATE") == "1" or "validate" in markexpr
    have_foam = shutil.which("interFoam") is not None
    require_foam = os.environ.get("WORKBENCH_REQUIRE_OPENFOAM") == "1"
    skip_validate = pytest.mark.skip(reason="long run: part of `tox -e validate` (WORKBENCH_VALIDATE=1)")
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
