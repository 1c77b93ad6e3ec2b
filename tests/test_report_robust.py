"""The report is always written: a case or a figure that cannot be made is a note in its place."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import workbench.execution.runner as runner
from workbench.model.case import load_case
from workbench.report import build_report

from helpers import impact_solver


def test_a_broken_run_or_snapshot_is_a_note_and_the_report_is_still_written(monkeypatch, tmp_path):
    solvers = {"openfoam": impact_solver("openfoam", 1.0, 0.0), "mps": impact_solver("mps", 1.2, 0.01)}
    monkeypatch.setattr(runner, "get_solver", lambda name: solvers[name])
    good = load_case("case1").with_end_time(3.0)
    good = replace(good, run=replace(good.run, snapshot_times=(2.0,)))
    broken = load_case("case2").with_end_time(3.0)
    root = tmp_path / "runs"
    for case in (good, broken):
        for name in solvers:
            runner.run_case(case, name, runs_root=root, show_progress=False)
    # case2: a probes file that is no longer numbers; case1: an unreadable field snapshot
    (next((root / "case2").glob("mps-*")) / "probes.csv").write_text("t,P1\nthis,is not a number\n")
    snap = next((root / "case1").glob("mps-*")) / "snapshots"
    snap.mkdir(exist_ok=True)
    (snap / "particles_t2.0000.vtu").write_text("<not a vtu>")
    res = build_report([good, broken], tmp_path / "out", runs_root=root, history_dir=tmp_path / "h",
                       baseline_dir=tmp_path / "b", record=False)
    html = res.html.read_text()
    assert res.pdf.stat().st_size > 10_000
    assert "case2: not compared" in html and "the comparison failed" in html
    assert "case1_field_2.0000: the figure could not be made" in html and "unreadable field snapshot" in html
    assert (res.folder / "figures" / "case1_P1_history.png").is_file()
    assert np.isfinite(res.metrics[0]["probes"]["P1"]["solvers"]["mps"]["summary"]["mean_peak_ratio"])
