"""Grid convergence (Celik et al. 2008) against known answers, and the study command on synthetic runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import workbench.execution.runner as runner
from workbench.compare.convergence import (DIVERGENT, MONOTONIC, OSCILLATORY, OSCILLATORY_DIVERGENT, check_resolutions,
                                           find_studies, grid_convergence, numerical_uncertainty,
                                           run_convergence_study)
from workbench.errors import InputError
from workbench.model.case import load_case
from workbench.solvers.base import SolverResult
from workbench.report.figures import convergence_figure

from helpers import SeriesSolver


def test_celik_table_1_example():
    """Celik et al. (2008), Table 1, first column: N = 18000, 8000, 4500 cells (2-D), phi = 6.063,
    5.972, 5.863; published p = 1.53, phi_ext = 6.1685, e_a21 = 1.5 %, e_ext21 = 1.7 %, GCI_fine21 = 2.2 %."""
    h = [(1 / n) ** 0.5 for n in (18000, 8000, 4500)]
    g = grid_convergence("phi", "-", h, [6.063, 5.972, 5.863])
    assert g.kind == MONOTONIC
    assert g.ratio_r21 == pytest.approx(1.5) and g.ratio_r32 == pytest.approx(4 / 3)
    assert g.order == pytest.approx(1.53, abs=0.005)
    assert g.extrapolated == pytest.approx(6.1685, abs=5e-4)
    assert 100 * g.e_a21 == pytest.approx(1.5, abs=0.05)
    assert 100 * g.e_ext21 == pytest.approx(1.7, abs=0.05)
    assert 100 * g.gci_fine21 == pytest.approx(2.2, abs=0.05)


@pytest.mark.parametrize("r21, r32", [(1.5, 1.5), (1.5, 2.0), (1.3, 1.7)])
def test_an_exact_power_law_gives_its_order_extrapolate_and_gci(r21, r32):
    h1 = 0.004
    h = [h1, h1 * r21, h1 * r21 * r32]
    exact, c, order = 2500.0, 3.0e6, 1.7
    phi = [exact * (1 + c * x ** order / exact) for x in h]
    g = grid_convergence("peak", "Pa", h[::-1], phi[::-1])  # any order of input
    assert g.kind == MONOTONIC and g.order == pytest.approx(order, rel=1e-9)
    assert g.extrapolated == pytest.approx(exact, rel=1e-9)
    assert g.gci_fine21 == pytest.approx(1.25 * abs(phi[0] - phi[1]) / phi[0] / (r21 ** order - 1), rel=1e-9)
    assert g.gci_by_grid[0] == pytest.approx(g.gci_fine21, rel=1e-9)
    assert g.asymptotic_ratio == pytest.approx(phi[0] / phi[1], rel=1e-9)  # 1 up to the normalisation by phi
    assert g.u_num(0) == pytest.approx(1.25 * abs(phi[0] - exact) / 1.15, rel=1e-9)


@pytest.mark.parametrize("values, kind", [([1.0, 1.1, 0.95], OSCILLATORY), ([1.0, 1.2, 1.3], DIVERGENT),
                                          ([1.0, 1.3, 1.1], OSCILLATORY_DIVERGENT)])
def test_oscillatory_and_divergent_studies_are_named_and_get_no_number(values, kind):
    g = grid_convergence("q", "-", [0.01, 0.015, 0.0225], values)
    assert g.kind == kind
    assert g.order is None and g.gci_fine21 is None and g.extrapolated is None and g.u_num(0) is None


def test_a_value_missing_on_one_grid_is_no_study():
    g = grid_convergence("q", "-", [0.01, 0.015, 0.0225], [1.0, None, 1.2])
    assert g.kind.startswith("not found") and g.order is None


def test_resolutions_need_three_spacings_refined_by_at_least_1_3():
    assert check_resolutions([0.0225, 0.01, 0.015]) == [0.01, 0.015, 0.0225]
    with pytest.raises(InputError, match="refinement ratio"):
        check_resolutions([0.01, 0.012, 0.02])
    with pytest.raises(InputError):
        check_resolutions([0.01, 0.02])


IMPACTS = [(1.2, 3000.0), (2.9, 3500.0)]
EXACT_ORDER = 2.0


def _peak_scale(h: float) -> float:
    return 1.0 + 400.0 * h ** EXACT_ORDER  # a peak that converges at second order


def test_the_study_runs_three_grids_reuses_them_and_finds_the_planted_order(monkeypatch, tmp_path):
    class Grid(SeriesSolver):
        name = "levelset"
        spacing = 0.02

        def pressure(self, t, settings):
            s = _peak_scale(settings["resolution"])
            return 200 + sum(s * a * np.exp(-0.5 * ((t - tk) / 0.004) ** 2) for tk, a in IMPACTS)

        def result(self, t, settings):
            return SolverResult(steps=len(t), counts={"cells": int(1 / settings["resolution"])},
                                resolution=settings["resolution"])

    import workbench.solvers.registry as registry
    from workbench.compare.case_compare import latest_runs

    monkeypatch.setattr(runner, "get_solver", lambda name: Grid())
    monkeypatch.setattr(registry, "get_solver", lambda name: Grid())
    case = load_case("case1").with_end_time(4.0)
    root = tmp_path / "runs"
    plan = runner.run_case(case, "levelset", profile="quick", runs_root=root, show_progress=False).record
    hs = [0.01, 0.015, 0.0225]
    path = run_convergence_study(case, "levelset", hs, runs_root=root, profile="quick", show_progress=False,
                                 draw=convergence_figure)
    # the study's runs are newer, but the report keeps showing the plan's run (the profile's own settings)
    assert latest_runs(case, root, profile="quick")["levelset"].path == plan.path
    doc = json.loads(path.read_text())
    assert doc["spacings"] == hs and (path.parent / "convergence.png").is_file()
    peaks = [q for q in doc["quantities"] if q["measure"] == "peak" and q["probe"] == "P1"]
    assert len(peaks) == 2
    for q in peaks:
        phi = q["values"]
        # our own Celik computation from the three run values (constant ratio 1.5: q(p) = 0)
        p = math.log((phi[2] - phi[1]) / (phi[1] - phi[0])) / math.log(1.5)
        assert q["kind"] == MONOTONIC and q["order"] == pytest.approx(p, rel=1e-9)
        assert q["gci_fine21"] == pytest.approx(1.25 * abs(phi[0] - phi[1]) / phi[0] / (1.5 ** p - 1), rel=1e-9)
        # the probe's peak is 200 + scale * a at the spike's sample, so the planted order shows
        assert p == pytest.approx(EXACT_ORDER, abs=0.05)
    times = [q for q in doc["quantities"] if q["measure"] == "time"]
    assert all(q["kind"] == "converged" for q in times)  # the same sample time on every grid
    # reused the second time, found by the report, and its u_num reaches the fine run
    mtimes = [p.stat().st_mtime for p in root.glob("case1/levelset-*/meta.json")]
    run_convergence_study(case, "levelset", hs, runs_root=root, profile="quick", show_progress=False)
    assert [p.stat().st_mtime for p in root.glob("case1/levelset-*/meta.json")] == mtimes
    studies = find_studies(case, root)
    assert len(studies) == 1
    u, why = numerical_uncertainty(studies, "levelset", doc["run_keys"][0], peaks[0]["quantity"])
    assert u == pytest.approx(peaks[0]["gci_fine21"] * peaks[0]["values"][0] / 1.15, rel=1e-9) and "fine" in why
    assert numerical_uncertainty(studies, "levelset", "other-run", peaks[0]["quantity"])[0] is None


def test_a_case_without_impacts_studies_its_free_sloshing_period(monkeypatch, tmp_path):
    """The period of a decaying oscillation that converges at second order: the study measures it
    from the centre of mass, as the verification check does, and finds the order."""
    import pandas as pd

    from workbench.verification.checks import CHECKS

    base_period = 2.0

    def period(h):
        return base_period * (1.0 + 30.0 * h ** 2)

    def wave(t, h):
        return np.exp(-0.05 * t) * np.sin(2 * np.pi * t / period(h))

    class Sloshing(SeriesSolver):
        name = "mps"
        spacing = 0.02

        def pressure(self, t, settings):
            return 1000 + 50 * wave(t, settings["resolution"])

        def after_run(self, case, settings, run_dir):
            t = run_dir.sampler.times
            centre = pd.DataFrame({"t": t, "x_m": 0.5 + 0.01 * wave(t, settings["resolution"]), "y_m": 0.05 + 0 * t})
            run_dir.write_table("centre_of_mass.csv", centre)

        def result(self, t, settings):
            return SolverResult(steps=len(t), counts={"particles": 1}, resolution=settings["resolution"])

    monkeypatch.setattr(runner, "get_solver", lambda name: Sloshing())
    case = CHECKS["free_sloshing"].case()
    hs = [0.01, 0.015, 0.0225]
    doc = json.loads(run_convergence_study(case, "mps", hs, runs_root=tmp_path, show_progress=False).read_text())
    (q,) = doc["quantities"]
    assert q["quantity"] == "free-sloshing period" and q["unit"] == "s"
    np.testing.assert_allclose(q["values"], [period(h) for h in hs], rtol=2e-3)
    assert q["kind"] == MONOTONIC and q["order"] == pytest.approx(2.0, abs=0.15)
    assert q["extrapolated"] == pytest.approx(base_period, rel=2e-3)
