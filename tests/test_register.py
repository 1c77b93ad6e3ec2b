"""The experiment's own scatter: impact registers (repeated experiments), a run's own largest
pressure between its samples, the scores of a peak against a register, ensembles of perturbed
members, and the report around them."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import workbench.execution.runner as runner
from workbench.compare.case_compare import compare_case
from workbench.compare.register_scores import compare_samples, ensemble_spread, percentile_in, score_peak
from workbench.errors import InputError
from workbench.experiment import load_experiment
from workbench.model.case import load_case
from workbench.rundir.directory import ProbeSampler, interval_maxima

from helpers import SeriesSolver, series_solver

SPHERIC = Path(__file__).resolve().parents[1] / "workbench" / "cases" / "data" / "spheric_test10"
REGISTER_FILE = SPHERIC / "repeatability" / "Water_4first_peak_lateral_impact_tto_0_85_H93_B1X.txt"


# ------------------------------------------------------------------------------------------------
# a run's own largest pressure between its samples
# ------------------------------------------------------------------------------------------------


def test_the_sampler_keeps_a_spike_that_falls_between_two_sample_times():
    s = ProbeSampler(np.array([0.0, 0.01, 0.02, 0.03]), ["P"])
    for t, v in ((0.0, 1.0), (0.004, 2.0), (0.0125, 50.0), (0.014, 3.0), (0.02, 4.0), (0.025, 9.0), (0.03, 5.0)):
        s.push(t, [v])
    samples = s.frame()["P"].to_numpy()
    maxima = s.maxima_frame()["P"].to_numpy()
    # the spike at 12.5 ms is in no sample, but in the maximum of (10 ms, 20 ms]
    assert samples.max() < 50.0
    np.testing.assert_allclose(maxima, [1.0, samples[1], 50.0, 9.0])
    assert np.all(maxima >= samples)


def test_interval_maxima_of_a_whole_series_equal_the_step_by_step_ones():
    rng = np.random.default_rng(3)
    times = np.linspace(0.0, 1.0, 101)
    raw_t = np.sort(rng.uniform(0.0, 1.0, 2000))
    raw_t[0] = 0.0
    raw = rng.normal(size=(len(raw_t), 2))
    stepwise = ProbeSampler(times, ["a", "b"])
    for t, v in zip(raw_t, raw):
        stepwise.push(t, v)
    stepwise.push(1.0, raw[-1])
    whole = ProbeSampler(times, ["a", "b"])
    whole.push_series(np.append(raw_t, 1.0), np.vstack([raw, raw[-1]]))
    np.testing.assert_allclose(whole.values, stepwise.values, atol=1e-12)
    np.testing.assert_allclose(whole.maxima, stepwise.maxima, atol=1e-12)
    np.testing.assert_allclose(interval_maxima(times, whole.values, np.append(raw_t, 1.0), np.vstack([raw, raw[-1]])),
                               stepwise.maxima, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# the register as experiment data
# ------------------------------------------------------------------------------------------------


def _own_reading_of_the_register() -> list[list[float]]:
    """The register file read here with the csv module: 102 rows of four peaks in mbar."""
    with open(REGISTER_FILE, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f, delimiter="\t"))
    assert rows[0][0] == "Pressure in mBar" and rows[1] == ["1st peak", "2nd peak", "3th peak", "4th peak"]
    return [[float(x) for x in r] for r in rows[2:] if r]


def test_the_spheric_register_loads_byte_for_byte_in_pascal():
    src = load_experiment(SPHERIC)
    reg = src.register_for("sensor1")
    assert reg is not None and reg.n_repetitions == 102 and reg.impacts == [1, 2, 3, 4]
    assert reg.units["p"] == "mbar" and reg.pa_per_unit == 100.0
    own = np.array(_own_reading_of_the_register())
    for k in reg.impacts:
        np.testing.assert_allclose(reg.values_of(k), 100.0 * own[:, k - 1], rtol=0, atol=1e-9)
    # the README of the data (computed from the file there): medians and central 95 % band in Pa
    medians = [3630, 4600, 4290, 4410]
    lows, highs = [2610, 3100, 2690, 2960], [5640, 8350, 8650, 8180]
    for k in reg.impacts:
        lo, med, hi = np.percentile(reg.values_of(k), [2.5, 50, 97.5])
        assert med == pytest.approx(medians[k - 1], abs=10) and lo == pytest.approx(lows[k - 1], abs=10)
        assert hi == pytest.approx(highs[k - 1], abs=10)
    # the register is no time series: comparisons never take it for the sensor's curve
    assert src.curve_for("sensor1").kind != "register"


REGISTER_SOURCE = '''
title = "a register of my own"
citation = "the test"
figure = "none"
obtained = "measured"
how = "written by the test"
time_origin = "t = 0 is the start of the run"
licence = "test data"
[[curve]]
file = "p1.csv"
kind = "series"
probe = "P1"
[[curve]]
name = "p1_register"
kind = "register"
probe = "P1"
file = "register.tsv"
impacts = ["first", "second", "third"]
units = { p = "kPa" }
delimiter = "tab"
header_line = 2
'''


def _write_source(folder: Path, register_rows: list[list[float]], series=None, source: str = REGISTER_SOURCE) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "source.toml").write_text(source)
    (folder / "register.tsv").write_text("Peak pressure in kPa\t\t\nfirst\tsecond\tthird\n"
                                         + "".join("\t".join(f"{x:.6f}" for x in r) + "\n" for r in register_rows))
    t, p = series if series is not None else (np.array([0.0, 1.0]), np.array([0.0, 0.0]))
    np.savetxt(folder / "p1.csv", np.column_stack([t, p]), delimiter=",", header="t,P1", comments="", fmt="%.9g")


@pytest.mark.parametrize("edit, key, words", [
    (lambda s: s.replace('impacts = ["first", "second", "third"]', 'impacts = ["first", "fourth"]'),
     "curve[2].file", "fourth"),
    (lambda s: s.replace('delimiter = "tab"', 'delimiter = "pipe"'), "curve[2].delimiter", "tab"),
    (lambda s: s.replace("header_line = 2", "header_line = 0"), "curve[2].header_line", "1 <= value"),
    (lambda s: s.replace('header_line = 2', ''), "curve[2].file", "Peak pressure"),
    (lambda s: s.replace('units = { p = "kPa" }', 'units = { p = "kpa" }'), "curve[2].units.p", "kPa"),
    (lambda s: s.replace('impacts = ["first", "second", "third"]', 'impacts = "first"'), "curve[2].impacts",
     "column of impact 1"),
    (lambda s: s.replace('kind = "register"', 'kind = "register"\ntime_offset = 1.0'), "curve[2].time_offset",
     "unknown key"),
])
def test_a_bad_register_is_one_line_naming_the_key(tmp_path, edit, key, words):
    _write_source(tmp_path / "src", [[1.0, 2.0, 3.0]] * 5, source=edit(REGISTER_SOURCE))
    with pytest.raises(InputError) as err:
        load_experiment(tmp_path / "src")
    text = str(err.value)
    assert "\n" not in text and key in text and words in text, text


def test_a_register_with_a_non_number_names_its_line(tmp_path):
    _write_source(tmp_path / "src", [[1.0, 2.0, 3.0]] * 5)
    f = tmp_path / "src" / "register.tsv"
    f.write_text(f.read_text().replace("2.000000", "n/a", 1))
    with pytest.raises(InputError, match=r"register.tsv: line 3: not numeric \(column 'second'\)"):
        load_experiment(tmp_path / "src")


# ------------------------------------------------------------------------------------------------
# scoring against a distribution: known answers
# ------------------------------------------------------------------------------------------------


def test_scores_of_a_peak_are_its_empirical_percentile_band_and_iqr_distance():
    values = np.arange(1.0, 101.0)  # 1 .. 100
    s = score_peak(values, 25.5)
    assert s["percentile"] == 25.0 and s["inside_band"]
    assert s["register"]["median"] == 50.5 and s["register"]["iqr"] == pytest.approx(75.25 - 25.75)
    assert s["iqr_distance"] == pytest.approx((25.5 - 50.5) / 49.5)
    assert not score_peak(values, 1.5)["inside_band"]  # below the 2.5 % point (3.475)
    assert not score_peak(values, 99.0)["inside_band"]  # above the 97.5 % point (97.525)
    assert percentile_in(values, 0.0) == 0.0 and percentile_in(values, 1000.0) == 100.0


def test_a_skewed_register_gets_an_empirical_band_not_mean_plus_minus_two_std():
    rng = np.random.default_rng(1)
    values = rng.lognormal(mean=8.3, sigma=0.45, size=2000)
    s = score_peak(values, values.min() * 1.01)
    assert values.mean() - 2 * values.std() < values.min()  # the normal band would reach below every value
    assert not s["inside_band"] and s["register"]["band_lo"] > values.min()


def test_two_samples_known_ratio_and_separation():
    rng = np.random.default_rng(7)
    register = rng.lognormal(8.3, 0.3, 300)
    same = compare_samples(register[:40] * 1.0, register[40:])
    assert same["mann_whitney_p"] > 0.01
    doubled = compare_samples(2.0 * register[:30], register)
    assert doubled["mann_whitney_p"] < 1e-6
    assert doubled["median_ratio_lo"] < doubled["median_ratio"] < doubled["median_ratio_hi"]
    assert doubled["median_ratio_lo"] < 2.0 * np.median(register[:30]) / np.median(register) * 1.0001
    spread = ensemble_spread([1.0, 2.0, 4.0])
    assert spread["median"] == 2.0 and spread["relative_spread"] == 1.5 and "interval_lo" not in spread
    assert "interval_lo" in ensemble_spread(np.arange(25.0))


# ------------------------------------------------------------------------------------------------
# the planted test: a register drawn from a known distribution, a solver whose peaks are known
# quantiles of it, through the whole comparison (case, source, runner, compare)
# ------------------------------------------------------------------------------------------------

IMPACT_TIMES = (1.0, 2.5, 4.0)  # of the planted tank's register (tests/conftest.py, PLANTED_TANK)


def _pulses(t, heights, width=0.02):
    out = np.zeros_like(t)
    for apex, h in zip(IMPACT_TIMES, heights):
        out = np.maximum(out, h * np.clip(1.0 - np.abs(t - apex) / width, 0.0, None))
    return out


def _planted_solver(heights, spike_offset: float):
    """A solver whose pulses peak ``spike_offset`` s after a sample time: the sample misses the top."""

    class Planted(SeriesSolver):
        name = "mps"

        def run(self, case, settings, run_dir, progress):
            t = np.sort(np.concatenate([run_dir.sampler.times, np.array(IMPACT_TIMES) + spike_offset]))
            p = _pulses(t - spike_offset, heights, width=0.0015)
            for ti, pi in zip(t, p):
                run_dir.sampler.push(ti, [pi])
            return self.result(t, settings)

    return Planted


def test_planted_register_gives_back_the_quantiles_the_solver_was_given(tmp_path, monkeypatch, planted_case_file):
    rng = np.random.default_rng(2014)
    n = 400
    # impact k of the register: a lognormal of its own median
    medians = np.array([3600.0, 4600.0, 4300.0])
    register = np.exp(rng.normal(np.log(medians), 0.3, size=(n, 3)))
    quantiles = np.array([10.0, 50.0, 99.0])  # the solver's peaks are these quantiles of each impact
    ordered = np.sort(register, axis=0)
    k = (quantiles / 100.0 * n).astype(int)  # between order statistics k-1 and k: exactly k below it
    heights = 0.5 * (ordered[k - 1, [0, 1, 2]] + ordered[k, [0, 1, 2]])
    t = np.round(np.arange(0.0, 5.0 + 1e-9, 0.001), 9)
    _write_source(tmp_path / "src", (register / 1000.0).tolist(), (t, _pulses(t, medians)))
    case = load_case(planted_case_file("planted_register", "src"))
    monkeypatch.setattr(runner, "get_solver", lambda name: _planted_solver(heights, 0.0004)())
    runner.run_case(case, "mps", runs_root=tmp_path / "runs", show_progress=False)
    pc = compare_case(case, runs_root=tmp_path / "runs").probes[0]
    rows = pc.register_rows["mps"]
    got = [r["percentile"] for r in rows]
    # the register was written in kPa with 6 decimals: 1e-3 Pa of rounding, far inside the gaps
    np.testing.assert_allclose(got, quantiles, atol=1e-9)
    assert [r["inside_band"] for r in rows] == [True, True, False]
    for r, h in zip(rows, heights):
        assert r["peak"] == pytest.approx(h, rel=1e-6)  # the top between two samples is kept ...
        assert r["sampled_peak"] < 0.8 * h  # ... which the 1 ms samples miss
        assert r["peak_from"] == "interval maxima"
    # against the distribution itself: its quantiles land on the right percentiles within sampling error
    from scipy import stats

    true_q = stats.lognorm.ppf(quantiles[:2] / 100.0, s=0.3, scale=medians[:2])
    for q, x, col in zip(quantiles[:2], true_q, register.T):
        sigma = 100.0 * np.sqrt(q / 100.0 * (1 - q / 100.0) / n)
        assert abs(percentile_in(col, x) - q) < 4 * sigma


# ------------------------------------------------------------------------------------------------
# the cross-check: the report's percentiles against a computation from the run directory and the
# register file that uses none of the workbench's code
# ------------------------------------------------------------------------------------------------


def own_register_percentiles(run_dir: Path, register_file: Path, impact_times, probe: str,
                             half_window: float = 0.3) -> list[float]:
    """Per impact: the share (%) of the register's repetitions strictly below the run's largest
    pressure within t_i +- half_window (its probe_maxima.csv), read with the csv module alone."""
    with open(run_dir / "probe_maxima.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = [float(r["t"]) for r in rows]
    p = [float(r[probe]) for r in rows]
    with open(register_file, newline="", encoding="utf-8") as f:
        reg = [[100.0 * float(x) for x in r] for r in list(csv.reader(f, delimiter="\t"))[2:] if r]
    out = []
    for k, ti in enumerate(impact_times):
        peak = max(pk for tk, pk in zip(t, p) if ti - half_window <= tk <= ti + half_window)
        column = [r[k] for r in reg]
        out.append(100.0 * sum(1 for v in column if v < peak) / len(column))
    return out


def test_report_percentiles_agree_with_an_independent_reading_of_the_files(tmp_path, monkeypatch):
    from workbench.report import build_report

    case = load_case("spheric10")
    stored = load_experiment(SPHERIC).peaks_for("sensor1")
    heights = [2800.0, 5200.0, 9000.0, 4000.0]

    def impacts(times):
        p = np.zeros_like(times)
        for ti, h in zip(stored["t"], heights):
            p = np.maximum(p, h * np.clip(1.0 - np.abs(times - ti) / 0.03, 0.0, None))
        return p

    monkeypatch.setattr(runner, "get_solver", lambda name: series_solver("levelset", impacts)())
    out = runner.run_case(case, "levelset", runs_root=tmp_path / "runs", show_progress=False)
    res = build_report([case], tmp_path / "report", runs_root=tmp_path / "runs", record=False, interactive=False,
                       history_dir=tmp_path / "history", baseline_dir=tmp_path / "baselines")
    metrics = json.loads((tmp_path / "report" / "spheric10" / "metrics.json").read_text())
    rows = metrics["probes"]["sensor1"]["register"]["rows"]["levelset"]
    mine = own_register_percentiles(out.path, REGISTER_FILE, list(stored["t"]), "sensor1")
    assert [r["percentile"] for r in rows] == pytest.approx(mine, abs=1e-6)  # metrics.json keeps 6 decimals
    assert [r["inside_band"] for r in rows] == [True, True, False, True]
    html = res.html.read_text()
    verdict = html.split('id="verification"')[0]
    assert "against the experiment's own scatter" in verdict and '<td class="warn">3/4</td>' in verdict
    assert (tmp_path / "report" / "figures" / "spheric10_sensor1_register.png").is_file()


def test_a_register_without_a_curve_scores_every_solver_the_reference_solver_too(tmp_path, monkeypatch,
                                                                                 planted_case_file):
    """A source of a register alone: the impacts are the reference solver's, and every solver, the
    reference included, is scored against the register."""
    source = REGISTER_SOURCE.split("[[curve]]\nfile = \"p1.csv\"")[0] + REGISTER_SOURCE.split(
        'probe = "P1"\n[[curve]]', 1)[1].join(["[[curve]]", ""])
    assert 'kind = "series"' not in source and 'kind = "register"' in source
    register = np.linspace(1000.0, 5000.0, 41)[:, None].repeat(3, axis=1)
    _write_source(tmp_path / "src", (register / 1000.0).tolist(), source=source)
    case = load_case(planted_case_file("register_only", "src"))
    heights = {"openfoam": [1500.0, 3000.0, 4900.0], "levelset": [6000.0, 2000.0, 3000.0]}
    monkeypatch.setattr(runner, "get_solver",
                        lambda name: series_solver(name, lambda t: _pulses(t, heights[name], width=0.02))())
    for name in heights:
        runner.run_case(case, name, runs_root=tmp_path / "runs", show_progress=False)
    pc = compare_case(case, runs_root=tmp_path / "runs").probes[0]
    assert pc.reference_kind == "solver:openfoam"
    for name, hs in heights.items():
        got = [r["percentile"] for r in pc.register_rows[name]]
        want = [percentile_in(register[:, 0], h) for h in hs]
        assert got == pytest.approx(want), name
