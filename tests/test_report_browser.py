"""The report as a reader gets it: the HTML rendered in headless Chromium (every figure loads, every
zoomable plot draws, no script error, nothing fetched from the network) and the PDF page by page
(each page holds what pdf_pages.json says: the verdict first, a figure on every figure page).

Chromium (Debian's `chromium`) is optional here, like OpenFOAM: the browser test is skipped where it
is missing, except where WORKBENCH_REQUIRE_CHROMIUM=1 (CI), where a missing browser fails it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import meshio
import numpy as np
import pytest

import workbench.execution.runner as runner
from workbench.model.case import load_case
from workbench.report import build_report
from workbench.rundir.snapshots import write_surface

from helpers import impact_series, series_solver

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars"]
IMPACTS = [(1.0, 3000.0), (2.7, 3600.0)]


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _write_fields(run_dir, case, t, kind):
    """A field snapshot written here with meshio, by no solver's code: the snapshot contract
    (workbench/rundir/snapshots.py) as an outside program would keep it, particles or cells."""
    folder = run_dir.path / "snapshots"
    folder.mkdir(parents=True, exist_ok=True)
    L, depth = case.tank.length, case.water.depth
    rho_g = case.fluid.density * case.gravity
    if kind == "particles":
        x, y = np.meshgrid(np.arange(0.01, L, 0.02), np.arange(0.01, depth, 0.02))
        pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
        mesh = meshio.Mesh(pts, [("vertex", np.arange(len(pts))[:, None])],
                           point_data={"pressure": rho_g * (depth - pts[:, 1]), "velocity": np.zeros((len(pts), 3)),
                                       "water_fraction": np.ones(len(pts))})
        meshio.write(folder / f"field_t{t:.4f}.vtu", mesh)
    else:
        nx, ny, h = 24, 12, L / 24
        xs, ys = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h)
        pts = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
        i, j = np.meshgrid(np.arange(nx), np.arange(ny))
        n0 = (j * (nx + 1) + i).ravel()
        quads = np.column_stack([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1])
        yc = (j.ravel() + 0.5) * h
        mesh = meshio.Mesh(pts, [("quad", quads)], cell_data={
            "water_fraction": [np.clip((depth - yc) / h + 0.5, 0.0, 1.0)], "velocity": [np.zeros((len(quads), 2))],
            "pressure": [np.clip(rho_g * (depth - yc), 0, None)]})
        meshio.write(folder / f"field_t{t:.4f}.vtu", mesh)
    write_surface(folder, t, [np.array([[0.0, depth], [L, depth]])])


def _solver(name, scale, shift, kind):
    def fields(self, case, settings, run_dir):
        for ts in case.run.snapshot_times:
            if kind:
                _write_fields(run_dir, case, ts, kind)

    return series_solver(name, lambda t: impact_series(t, scale, shift, IMPACTS, quiet=(400.0, 150.0)), spacing=0.02,
                         counts={"fluid_particles": 990, "wall_particles": 300}, after_run=fields)()


@pytest.fixture(scope="module")
def small_report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    solvers = {"openfoam": _solver("openfoam", 1.0, 0.0, "cells"), "mps": _solver("mps", 1.2, 0.008, "particles"),
               "mps-traditional": _solver("mps-traditional", 1.6, 0.003, "particles"),
               "linear": _solver("linear", 0.2, 0.0, None)}
    saved = runner.get_solver
    runner.get_solver = lambda name: solvers[name]
    try:
        case = load_case("case1").with_end_time(3.5)
        case = replace(case, run=replace(case.run, snapshot_times=(1.0,)))
        for name in solvers:
            runner.run_case(case, name, runs_root=tmp / "runs", show_progress=False)
        res = build_report([case], tmp / "out", runs_root=tmp / "runs", history_dir=tmp / "h", baseline_dir=tmp / "b")
    finally:
        runner.get_solver = saved
    return res


def test_the_html_needs_no_network_and_prints_counts_in_words(small_report):
    html = small_report.html.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']https?://""", html), "the report must load nothing from the net"
    assert (small_report.folder / "plotly.min.js").stat().st_size > 1_000_000
    assert "fluid particles 990, wall particles 300" in html and "{'fluid_particles'" not in html
    # verdict first, before the verification and the cases
    assert html.index('id="verdict"') < html.index('id="verification"') < html.index('id="case-case1"')
    for script in re.findall(r'<script src="([^"]+)"', html):
        assert (small_report.folder / script).is_file(), script


def test_zoomable_data_are_decimated_outside_the_impact_windows_only(small_report):
    text = (small_report.folder / "interactive" / "ts-case1-P1.js").read_text()
    spec = json.loads(text.split("] = ", 1)[1].rstrip().rstrip(";"))
    mps = next(tr for tr in spec["data"] if tr["name"] == "mps")
    t = np.array(mps["x"])
    assert len(t) < 0.6 * 3501  # thinned
    for apex, _ in IMPACTS:  # every sample kept around each impact
        near = t[(t > apex - 0.05) & (t < apex + 0.05)]
        assert len(near) >= 99
        assert max(mps["y"][k] for k in np.flatnonzero((t > apex) & (t < apex + 0.03))) > 3000


@pytest.mark.skipif(_chromium() is None and os.environ.get("WORKBENCH_REQUIRE_CHROMIUM") != "1",
                    reason="Chromium is not installed (apt-get install -y chromium)")
def test_the_html_renders_in_headless_chromium_with_every_figure_and_no_script_error(small_report, tmp_path):
    browser = _chromium()
    assert browser is not None, "WORKBENCH_REQUIRE_CHROMIUM=1 but no chromium on the PATH"
    out = subprocess.run([browser, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                          "--virtual-time-budget=20000", "--dump-dom", small_report.html.resolve().as_uri()],
                         capture_output=True, text=True, timeout=180)
    found = re.search(r'<pre id="wb-page-check"[^>]*>([^<]*)</pre>', out.stdout)
    assert found, f"the page check did not run: {out.stderr[-2000:]}"
    check = json.loads(found.group(1).replace("&quot;", '"'))
    assert check["errors"] == [], check["errors"]
    assert check["broken_images"] == [] and check["images"] >= 8
    assert check["live_divs"] == 4 and check["live_drawn"] == 4 and check["live_failed"] == []


def _pdf_pages(pdf: Path) -> int:
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    return int(re.search(r"Pages:\s+(\d+)", info).group(1))


@pytest.mark.skipif(shutil.which("pdftoppm") is None or shutil.which("pdftotext") is None,
                    reason="poppler-utils (pdftoppm, pdftotext) not installed")
def test_the_pdf_holds_its_figures_page_by_page(small_report, tmp_path):
    pages = json.loads((small_report.folder / "pdf_pages.json").read_text())["pages"]
    assert _pdf_pages(small_report.pdf) == len(pages)
    names = [p["name"] for p in pages]
    assert names[0] == "verdict"
    for must in ("case1_P1_history", "case1_P1_zoom", "case1_P1_schemes", "case1_P1_impacts", "case1_field_1.0000"):
        assert must in names, must
    from PIL import Image

    for p in pages:
        stem = tmp_path / f"page{p['page']}"
        subprocess.run(["pdftoppm", "-r", "30", "-f", str(p["page"]), "-l", str(p["page"]), "-png", "-singlefile",
                        str(small_report.pdf), str(stem)], check=True)
        pixels = np.asarray(Image.open(f"{stem}.png").convert("L"), dtype=float)
        assert (pixels < 200).mean() > 0.003, f"page {p['page']} ({p['name']}) is blank"
        text = subprocess.run(["pdftotext", "-f", str(p["page"]), "-l", str(p["page"]), str(small_report.pdf), "-"],
                              capture_output=True, text=True, check=True).stdout
        if p["name"] == "verdict":
            assert "Verdict" in text and "mps" in text
        elif p["kind"] == "figure" and p.get("file"):
            words = " ".join(p["caption"].split()[:4])
            assert " ".join(text.split()).find(words) >= 0, f"page {p['page']}: caption {words!r} not found"
