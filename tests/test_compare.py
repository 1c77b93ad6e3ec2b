"""Comparison operators against known answers, and the report built from synthetic runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import workbench.execution.runner as runner
from workbench.model.case import load_case
from workbench.compare.case_compare import compare_case
from workbench.signals.measures import best_lag, error_norms, high_frequency_share, oscillation_period, window_extremes
from workbench.report.history import check_baseline, load_history, write_baseline
from workbench.report import build_report

from helpers import IMPACTS, impact_solver, series_solver


def test_window_extremes_known_answer():
    t = np.arange(1, 21) * 0.001  # 1..20 ms
    p = np.arange(1, 21, dtype=float)
    env = window_extremes(t, p, 0.005)
    np.testing.assert_allclose(env["t"], [0.0025, 0.0075, 0.0125, 0.0175])
    np.testing.assert_allclose(env["p_min"], [1, 6, 11, 16])
    np.testing.assert_allclose(env["p_max"], [5, 10, 15, 20])


def test_best_lag_finds_a_known_shift():
    t = np.arange(0, 10, 0.001)
    ref = np.sin(2 * np.pi * t / 1.7) + 0.3 * np.sin(2 * np.pi * t / 0.37)
    late = np.sin(2 * np.pi * (t - 0.042) / 1.7) + 0.3 * np.sin(2 * np.pi * (t - 0.042) / 0.37)
    lag, corr = best_lag(t, ref, t, late, 0.25)
    assert lag == pytest.approx(0.042, abs=1.5e-3) and corr > 0.999


def test_high_frequency_share_of_a_known_mix():
    t = np.arange(0, 2, 0.001)
    p = np.sin(2 * np.pi * 10 * t) + 0.5 * np.sin(2 * np.pi * 100 * t)
    assert high_frequency_share(t, p, 50.0) == pytest.approx(0.25 / 1.25, rel=1e-6)
    assert high_frequency_share(t, np.sin(2 * np.pi * 5 * t), 50.0) < 1e-6


def test_oscillation_period_is_that_of_the_component_that_carries_the_record():
    """A real record (tests/data/deep_tank_centre_of_mass.csv, a clean free oscillation whose zero
    crossings come every 0.46 s) on which the two-component fit hands mode 1 to its second component
    and leaves its first a tiny growing remainder near the spectrum's peak. The period returned is
    the carrying component's (0.919 s), not the remainder's (0.996 s, what was returned before: a
    +5.8 % period error in a check where the other members gave -1.9 to -2.4 %)."""
    record = pd.read_csv(Path(__file__).parent / "data" / "deep_tank_centre_of_mass.csv", comment="#")
    t, x = record.t.to_numpy(), record.x_m.to_numpy()
    linear = 0.9431566  # the tank's mode-1 period, linear theory
    fit = oscillation_period(t, x, band=(0.3 / linear, 3.0 / linear))
    centred = x - x.mean()
    crossings = t[np.flatnonzero(np.diff(np.sign(centred)))]
    assert fit["period"] == pytest.approx(2.0 * np.diff(crossings).mean(), rel=0.01)
    assert fit["amplitude"] > 0.3 * (x.max() - x.min()) / 2.0  # the carrying component, not a remainder


def test_error_norms_known_answer():
    t = np.linspace(0, 1, 1001)
    e = error_norms(t, np.sin(2 * np.pi * t), t, np.sin(2 * np.pi * t) + 0.1)
    assert e["rms_pa"] == pytest.approx(0.1) and e["nrms"] == pytest.approx(0.05) and e["correlation"] == pytest.approx(1)


@pytest.fixture
def synthetic_runs(monkeypatch, runs_root):
    solvers = {"openfoam": impact_solver("openfoam", 1.0, 0.0), "mps": impact_solver("mps", 1.2, 0.010)}
    monkeypatch.setattr(runner, "get_solver", lambda name: solvers[name])
    case = load_case("case1").with_end_time(6.0)
    for name in solvers:
        runner.run_case(case, name, runs_root=runs_root, show_progress=False)
    return case


def test_case_comparison_recovers_known_peak_and_timing_errors(synthetic_runs, runs_root):
    cmp = compare_case(synthetic_runs, runs_root=runs_root)
    assert list(cmp.runs) == ["mps", "openfoam"]
    pc = cmp.probes[0]
    assert pc.reference_kind == "solver:openfoam"  # case1 has no experiment
    np.testing.assert_allclose(pc.reference_impacts["t"], [t for t, _ in IMPACTS], atol=1e-3)
    m = pc.impacts["mps"]
    quiet = 500 + 200 * np.sin(2 * np.pi * m["t_ref"].to_numpy() / 1.7)
    expected = (1.2 * np.array([a for _, a in IMPACTS]) + quiet) / (np.array([a for _, a in IMPACTS]) + quiet)
    np.testing.assert_allclose(m["peak_ratio"], expected, rtol=0.01)
    np.testing.assert_allclose(m["timing_error_ms"], 10.0, atol=1.01)
    s = pc.summary["mps"]
    assert s["n_matched"] == 3 and s["mean_abs_timing_error_ms"] == pytest.approx(10.0, abs=1.01)
    assert s["best_lag_ms"] == pytest.approx(10.0, abs=1.01)  # the spikes dominate the correlation


def test_report_says_what_it_compares_and_tracks_history(synthetic_runs, runs_root, tmp_path):
    out = tmp_path / "report"
    hist, base = tmp_path / "history", tmp_path / "baselines"
    res = build_report([synthetic_runs], out, runs_root=runs_root, history_dir=hist, baseline_dir=base,
                       update_baseline=True)
    html = res.html.read_text()
    assert "No experiment curves are available for this case" in html
    assert "ASSUMED" in html and "solver openfoam" in html
    assert res.pdf.stat().st_size > 10_000 and (out / "figures" / "case1_P1_history.png").is_file()
    metrics = json.loads((out / "case1" / "metrics.json").read_text())
    ratio = metrics["probes"]["P1"]["solvers"]["mps"]["summary"]["mean_peak_ratio"]
    assert 1.1 < ratio < 1.2
    assert not res.regressions
    h = load_history(hist)
    assert set(h["solver"]) == {"mps"} and "mean_abs_peak_error_pct" in set(h["metric"])
    # a worse run is flagged against the baseline
    worse = json.loads(json.dumps(metrics))
    worse["probes"]["P1"]["solvers"]["mps"]["summary"]["mean_abs_peak_error_pct"] += 20
    assert any("mean_abs_peak_error_pct" in r for r in check_baseline(worse, base))
    write_baseline(worse, base)
    assert check_baseline(metrics, base) == []


def test_a_failed_run_with_samples_is_shown_as_incomplete_and_not_tracked(tmp_path):
    """A run that crashed late still has real samples: the comparison uses them, labels the run
    INCOMPLETE with its stop time, and the metrics history leaves it out."""
    import shutil

    from workbench.compare.case_compare import latest_runs, run_status
    from workbench.report.history import metric_rows

    case = load_case("case1").with_end_time(1.0)
    root = tmp_path / "runs"
    done = runner.run_case(case, "linear", runs_root=root, show_progress=False).record
    # the same samples as a second solver's run that failed at 0.9 s
    failed = done.path.parent / "lineartwin-0"
    shutil.copytree(done.path, failed)
    meta = json.loads((failed / "meta.json").read_text())
    meta.update(solver="lineartwin", status="failed", failed_time=0.9, error="interFoam failed: killed")
    (failed / "meta.json").write_text(json.dumps(meta))
    runs = latest_runs(case, root)
    assert set(runs) == {"linear", "lineartwin"}
    assert run_status(runs["linear"]) == "complete"
    assert run_status(runs["lineartwin"]).startswith("INCOMPLETE (stopped at t = 0.9 s)")
    assert set(latest_runs(case, root, include_incomplete=False)) == {"linear"}
    # a newer run of that solver that failed sooner does not replace the one that got further
    sooner = done.path.parent / "lineartwin-1"
    shutil.copytree(failed, sooner)
    meta.update(failed_time=0.3, finished="2999-01-01T00:00:00+00:00")  # the newest
    (sooner / "meta.json").write_text(json.dumps(meta))
    assert latest_runs(case, root)["lineartwin"].path == failed
    # a complete run of a third solver: compared with the reference (linear) and tracked, while
    # the incomplete run is compared but not tracked
    copy = done.path.parent / "linearcopy-0"
    shutil.copytree(done.path, copy)
    meta_copy = json.loads((copy / "meta.json").read_text())
    meta_copy.update(solver="linearcopy")
    (copy / "meta.json").write_text(json.dumps(meta_copy))
    metrics = compare_case(case, latest_runs(case, root)).to_json()
    assert set(metrics["probes"]["P1"]["solvers"]) == {"lineartwin", "linearcopy"}
    assert {r["solver"] for r in metric_rows(metrics)} == {"linearcopy"}


# ------------------------------------------------------------------------------------------------
# a case of our own with a known-answer "experiment" (source format): impulse, rise time,
# Sprague-Geers and timing come out exactly
# ------------------------------------------------------------------------------------------------

PLANTED = [(1.0, 3000.0), (2.5, 4000.0), (4.0, 2500.0)]  # (apex time, height) of triangle pulses
RAMP_UP, RAMP_DOWN = 0.008, 0.024  # s


def planted_pressure(t, scale=1.0, shift=0.0):
    """Triangle pulses on a zero level (a probe that is dry between impacts)."""
    out = np.zeros_like(t)
    for apex, height in PLANTED:
        a = apex + shift
        up = (t > a - RAMP_UP) & (t <= a)
        down = (t > a) & (t < a + RAMP_DOWN)
        out[up] += scale * height * (t[up] - (a - RAMP_UP)) / RAMP_UP
        out[down] += scale * height * ((a + RAMP_DOWN) - t[down]) / RAMP_DOWN
    return out


PLANTED_SOURCE = '''
title = "planted known answer"
citation = "the test itself"
figure = "none"
obtained = "measured"
how = "triangle pulses written by the test"
time_origin = "t = 0 is the start of the run"
licence = "test data"
[[curve]]
file = "p1.csv"
kind = "series"
probe = "P1"
'''


def test_a_planted_experiment_gives_exact_impulse_rise_time_sprague_geers_and_timing(tmp_path, monkeypatch,
                                                                                      planted_case_file):
    from workbench.signals.impact_measures import sprague_geers

    (tmp_path / "planted_source").mkdir()
    t = np.round(np.arange(0.0, 5.0 + 1e-9, 0.001), 9)
    np.savetxt(tmp_path / "planted_source" / "p1.csv", np.column_stack([t, planted_pressure(t)]),
               delimiter=",", header="t,P1", comments="", fmt="%.9g")
    (tmp_path / "planted_source" / "source.toml").write_text(PLANTED_SOURCE)
    case = load_case(planted_case_file("planted", "planted_source"))
    scale, shift = 1.3, 0.006  # the solver: every pulse 30 % higher and 6 ms late

    planted = series_solver("mps", lambda times: planted_pressure(times, scale, shift))
    monkeypatch.setattr(runner, "get_solver", lambda name: planted())
    runner.run_case(case, "mps", runs_root=tmp_path / "runs", show_progress=False)
    pc = compare_case(case, runs_root=tmp_path / "runs").probes[0]
    assert pc.reference_kind == "experiment"
    m = pc.impacts["mps"]
    np.testing.assert_allclose(m["timing_error_ms"], 6.0, atol=1e-6)
    np.testing.assert_allclose(m["peak_ratio"], scale, rtol=1e-9)
    np.testing.assert_allclose(m["impulse_ref"], [0.5 * h * (RAMP_UP + RAMP_DOWN) for _, h in PLANTED], rtol=1e-9)
    np.testing.assert_allclose(m["impulse_ratio"], scale, rtol=1e-9)
    np.testing.assert_allclose(m["impulse_error_pct"], 30.0, rtol=1e-7)
    np.testing.assert_allclose(m["rise_time_ref_ms"], 0.8 * 1000 * RAMP_UP, rtol=1e-9)
    np.testing.assert_allclose(m["rise_time_ms"], 0.8 * 1000 * RAMP_UP, rtol=1e-9)
    s = pc.summary["mps"]
    assert s["mean_abs_impulse_error_pct"] == pytest.approx(30.0, rel=1e-7)
    assert s["mean_rise_time_ms"] == pytest.approx(6.4, rel=1e-9)
    # whole-record Sprague-Geers: M exactly the scale (the pulses lie inside the record), P from the
    # pulse's own overlap with its shifted copy, computed here from the definition
    ref, sim = planted_pressure(t), planted_pressure(t, scale, shift)
    i_mm, i_cc, i_mc = (np.trapezoid(a * b, t) for a, b in ((ref, ref), (sim, sim), (ref, sim)))
    assert s["sg_m"] == pytest.approx(scale - 1.0, rel=1e-9)
    assert s["sg_p"] == pytest.approx(np.arccos(i_mc / np.sqrt(i_mm * i_cc)) / np.pi, rel=1e-9)
    assert s["sg_c"] == pytest.approx(np.hypot(scale - 1.0, s["sg_p"]), rel=1e-9)
    # per impact: over the reference's window (apex - 8 ms .. apex + 24 ms)
    for k, (apex, _) in enumerate(PLANTED):
        inside = (t >= apex - RAMP_UP - 1e-9) & (t <= apex + RAMP_DOWN + 1e-9)
        assert m["window_start_ref"][k] == pytest.approx(apex - RAMP_UP, abs=1e-9)
        want = sprague_geers(t[inside], ref[inside], sim[inside])
        assert m["sg_p"][k] == pytest.approx(want["sg_p"], rel=1e-6)
        assert m["sg_m"][k] == pytest.approx(want["sg_m"], rel=1e-6)
