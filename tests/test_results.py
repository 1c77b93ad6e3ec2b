"""Run directories: sampling, keys, reuse, atomic completion, failures that keep what was written."""

from __future__ import annotations

import json

import numpy as np
import pytest

import workbench.execution.runner as runner
from workbench.solvers.settings import SettingTable
from workbench.model.case import load_case
from workbench.errors import SolverFailure, WorkbenchError
from workbench.rundir.directory import ProbeSampler, find_runs, is_complete, load_run, run_key
from workbench.solvers.base import Solver, SolverResult


def test_sampler_interpolates_linearly_onto_sample_times():
    s = ProbeSampler(np.arange(0, 1.01, 0.1), ["a", "b"])
    s.push(0.0, [0.0, 1.0])
    for t in (0.07, 0.33, 0.71, 1.0):
        s.push(t, [t * 10, 1.0 - t])  # linear in t: interpolation must be exact
    df = s.frame()
    assert list(df.columns) == ["t", "a", "b"] and len(df) == 11
    np.testing.assert_allclose(df["a"], df["t"] * 10, atol=1e-12)
    np.testing.assert_allclose(df["b"], 1.0 - df["t"], atol=1e-12)


def test_sampler_series_covers_only_what_it_was_given():
    s = ProbeSampler(np.arange(0, 1.01, 0.1), ["a"])
    t = np.array([0.0, 0.25, 0.52])
    s.push_series(t, 2 * t[:, None])
    assert s.filled == 6 and not s.done
    np.testing.assert_allclose(s.frame()["a"], 2 * np.arange(6) * 0.1, atol=1e-12)


class FakeSolver(Solver):
    """Constant pressure; fails after `fail_at` seconds when asked to."""

    name = "fake"
    settings = SettingTable.from_defaults({"fail_at": -1.0, "resolution": 0.01}, {"fail_at": "time to fail at (negative: never)", "resolution": "unused"})

    def run(self, case, settings, run_dir, progress):
        t, step = 0.0, 0
        while t < case.run.end_time - 1e-12:
            t = min(t + 0.0037, case.run.end_time)
            step += 1
            if 0 <= settings["fail_at"] <= t:
                raise SolverFailure("NaN in pressure", time=t, step=step)
            run_dir.sampler.push(t, [100.0] * len(case.probes))
            if step == 1:
                run_dir.sampler.push(0.0, [100.0] * len(case.probes))
        return SolverResult(steps=step, counts={"cells": 1})


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(runner, "get_solver", lambda name: FakeSolver())


def test_complete_run_is_reused_and_forced_runs_replace_it(fake, runs_root):
    case = load_case("case1").with_end_time(0.2)
    a = runner.run_case(case, "fake", runs_root=runs_root, show_progress=False)
    assert not a.reused and a.record.complete
    meta = a.record.meta
    for key in ("case", "solver", "variant", "settings", "resolution", "counts", "steps", "wall_time_s",
                "status", "error", "package_version", "git_commit", "packages"):
        assert key in meta
    assert meta["packages"]["numpy"] == np.__version__  # what can change a run's last bits
    df = a.record.probes()
    assert list(df.columns) == ["t", "P1", "P2", "P3", "P4"] and len(df) == 201
    np.testing.assert_allclose(np.diff(df["t"]), 0.001, atol=1e-9)
    b = runner.run_case(case, "fake", runs_root=runs_root, show_progress=False)
    assert b.reused and b.path == a.path
    c = runner.run_case(case, "fake", runs_root=runs_root, force=True, show_progress=False)
    assert not c.reused and c.path == a.path and c.record.complete
    assert [r.path for r in find_runs(runs_root)] == [a.path]


def test_key_changes_with_settings_and_case():
    case = load_case("case1")
    k = run_key(case, "fake", "1", {"resolution": 0.01})
    assert k == run_key(load_case("case1"), "fake", "1", {"resolution": 0.01})
    assert k != run_key(case, "fake", "1", {"resolution": 0.02})
    assert k != run_key(case.with_end_time(5.0), "fake", "1", {"resolution": 0.01})
    assert k != run_key(case, "fake", "2", {"resolution": 0.01})


def test_failed_run_keeps_its_samples_and_says_where(fake, runs_root):
    case = load_case("case1").with_end_time(0.2)
    with pytest.raises(WorkbenchError, match=r"NaN in pressure, at t = 0\.1\d* s, step \d+"):
        runner.run_case(case, "fake", {"fail_at": 0.1}, runs_root=runs_root, show_progress=False)
    [path] = list((runs_root / "case1").glob("fake-*"))
    rec = load_run(path)
    assert rec.status == "failed" and not rec.complete and "NaN" in rec.meta["error"]
    assert rec.meta["failed_step"] > 0 and 0.09 < rec.meta["failed_time"] < 0.11
    df = rec.probes()
    assert 90 <= len(df) <= 101 and (df["P1"] == 100.0).all()
    assert find_runs(runs_root) == []


def test_failed_forced_rerun_never_destroys_a_complete_run(fake, runs_root, monkeypatch):
    case = load_case("case1").with_end_time(0.1)
    good = runner.run_case(case, "fake", runs_root=runs_root, show_progress=False)
    monkeypatch.setattr(FakeSolver, "default_settings", lambda self, c, p="default": {"fail_at": 0.05, "resolution": 0.01})
    # same key as the complete run only if settings equal: build the failing run on the good run's key
    monkeypatch.setattr(runner, "run_directory_for", lambda *a, **k: good.path)
    with pytest.raises(WorkbenchError, match=r"\.failed"):
        runner.run_case(case, "fake", runs_root=runs_root, force=True, show_progress=False)
    assert load_run(good.path).complete
    assert load_run(good.path.with_name(good.path.name + ".failed")).status == "failed"


def test_interrupted_run_is_never_complete(fake, runs_root):
    case = load_case("case1").with_end_time(0.1)
    first = runner.run_case(case, "fake", runs_root=runs_root, show_progress=False)
    # simulate a process killed mid-run: a staging folder with status "running"
    staging = first.path.with_name(f".{first.path.name}.partial")
    staging.mkdir()
    (staging / "meta.json").write_text(json.dumps({"status": "running"}))
    assert not is_complete(staging) and is_complete(first.path)
    meta = json.loads((first.path / "meta.json").read_text())
    meta["status"] = "running"
    (first.path / "meta.json").write_text(json.dumps(meta))
    again = runner.run_case(case, "fake", runs_root=runs_root, show_progress=False)
    assert not again.reused and again.record.complete and not staging.exists()
