"""The report is always written: a case or a figure that cannot be made is a note in its place, and
nothing is cut (a verdict longer than a page goes on over the next pages)."""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest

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
    (snap / "field_t2.0000.vtu").write_text("<not a vtu>")
    res = build_report([good, broken], tmp_path / "out", runs_root=root, history_dir=tmp_path / "h",
                       baseline_dir=tmp_path / "b", record=False)
    html = res.html.read_text()
    assert res.pdf.stat().st_size > 10_000
    assert "case2: not compared" in html and "the comparison failed" in html
    assert "case1_field_2.0000: the figure could not be made" in html and "unreadable field snapshot" in html
    assert (res.folder / "figures" / "case1_P1_history.png").is_file()
    assert np.isfinite(res.metrics[0]["probes"]["P1"]["solvers"]["mps"]["summary"]["mean_peak_ratio"])


VERDICT_SOLVERS = ["mps", "mps-traditional", "mps-enhanced", "levelset", "openfoam", "linear"]


def _pdf_text(pdf, page: int) -> str:
    return subprocess.run(["pdftotext", "-layout", "-f", str(page), "-l", str(page), str(pdf), "-"],
                          capture_output=True, text=True, check=True).stdout


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="poppler-utils (pdftotext) not installed")
def test_a_verdict_longer_than_a_page_goes_on_over_pages_and_cuts_nothing(monkeypatch, tmp_path):
    """Three cases of six solvers, the first against a register (spheric10), take more than one A4
    page: the verdict goes on over as many pages as it needs, each after the first headed
    "continued", and every row of every table and every sentence is in the PDF (the last case's
    table was cut before)."""
    from workbench.compare.case_compare import compare_case
    from workbench.report.verdict import case_verdict

    solvers = {name: impact_solver(name, 1.0 + 0.1 * k, 0.002 * k) for k, name in enumerate(VERDICT_SOLVERS)}
    monkeypatch.setattr(runner, "get_solver", lambda name: solvers[name])
    cases = [load_case("spheric10")] + [load_case(c).with_end_time(3.0) for c in ("case1", "case2")]
    cases = [replace(c, probes=c.probes[:1], run=replace(c.run, snapshot_times=())) for c in cases]
    root = tmp_path / "runs"
    for case in cases:
        for name in solvers:
            runner.run_case(case, name, runs_root=root, show_progress=False)
    res = build_report(cases, tmp_path / "out", runs_root=root, history_dir=tmp_path / "h",
                       baseline_dir=tmp_path / "b", record=False, interactive=False)
    pages = json.loads((res.folder / "pdf_pages.json").read_text())["pages"]
    verdict_pages = [p["page"] for p in pages if p["name"].startswith("verdict")]
    assert [p["name"] for p in pages[:len(verdict_pages)]] == ["verdict"] + [f"verdict_{k}" for k in
                                                                            range(2, len(verdict_pages) + 1)]
    assert len(verdict_pages) >= 2
    texts = [_pdf_text(res.pdf, k) for k in verdict_pages]
    for k, text in enumerate(texts, 1):
        assert f"page {k} of {len(texts)}" in text
        assert ("reference (continued)" in text) == (k > 1), text[:200]
    text = " ".join(" ".join(texts).split())
    verdicts = [case_verdict(compare_case(c, runs_root=root), []) for c in cases]
    assert verdicts[0]["register"] is not None and verdicts[-1]["case"] == "case2"
    for v in verdicts:
        tables = [[[r["solver"]] + [c["text"] for c in r["cells"]] for r in v["rows"]]]
        if v["register"]:
            tables.append([[r["solver"], r["band"]["text"]] + [c["text"] for c in r["cells"]]
                           for r in v["register"]["rows"]])
            sentences = v["register"]["sentences"] + v["sentences"]
        else:
            sentences = v["sentences"]
        assert {row[0] for row in tables[0]} | {"openfoam"} == set(VERDICT_SOLVERS)  # openfoam: case1's reference
        for rows in tables:
            for row in rows:
                assert " ".join(row) in text, f"{v['case']}: row {row} is not in the PDF"
        for sentence in sentences + [v["closest"]]:  # wrapped lines may break after a hyphen
            assert "".join(sentence.split()) in "".join(text.split()), f"{v['case']}: {sentence[:60]!r} is not in the PDF"
