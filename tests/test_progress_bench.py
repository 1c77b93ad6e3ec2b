"""The progress line of long runs and `workbench bench`."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

import workbench.execution.progress as progress_mod
from workbench.execution.progress import NullProgress, Progress, format_seconds


def test_format_seconds():
    assert format_seconds(0) == "00:00"
    assert format_seconds(61.4) == "01:01"
    assert format_seconds(3725) == "1:02:05"
    assert format_seconds(float("nan")) == "--:--" and format_seconds(float("inf")) == "--:--"


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_line_shows_simulated_time_wall_time_and_an_eta_from_the_rate(monkeypatch):
    """The ETA is measured from the first update on (start-up cost is not extrapolated): 1 s of
    simulated time in 10 s of wall time after the first update, 8 s left -> ETA 80 s."""
    clock = _Clock()
    monkeypatch.setattr(progress_mod.time, "perf_counter", clock)
    out = io.StringIO()
    p = Progress(10.0, label="case1/mps", stream=out, log_every=0.0)
    clock.now += 30.0  # start-up: meshing, compilation
    p.update(1.0)
    clock.now += 10.0
    p.update(2.0, info="dt=1e-3")
    line = out.getvalue().strip().splitlines()[-1]
    assert line.startswith("case1/mps [")
    assert "t = 2.000/10 s" in line and "wall 00:40" in line and "ETA 01:20" in line and "dt=1e-3" in line


def test_progress_in_a_log_prints_a_line_every_log_every_seconds_and_runs_its_hooks(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(progress_mod.time, "perf_counter", clock)
    out = io.StringIO()
    p = Progress(1.0, stream=out, log_every=10.0)
    calls = []
    p.hooks.append(lambda: calls.append(1))
    for k in range(100):  # 100 updates over 25 s of wall time: a line every 10 s
        clock.now += 0.25
        p.update(k / 100)
    assert len(calls) == 100
    assert len(out.getvalue().splitlines()) == 3
    p.close()
    assert len(out.getvalue().splitlines()) == 4  # the final line


def test_null_progress_writes_nothing(capsys):
    p = NullProgress(5.0)
    p.update(1.0, info="x")
    p.message("meshing")
    p.close()
    assert capsys.readouterr().err == ""


def test_bench_measures_a_solver_and_writes_its_figures(tmp_path):
    """`workbench bench linear`: a warm-up, then one measured run per bench setting, figures as JSON,
    the 10 s projection = wall time x 10 / simulated time."""
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, "-m", "workbench", "bench", "linear", "--end-time", "0.5", "--json", out],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert data["warmup_s"] > 0 and len(data["figures"]) == 1
    fig = data["figures"][0]
    assert fig["solver"] == "linear" and fig["simulated_s"] == 0.5 and fig["steps"] > 0
    assert fig["projected_wall_for_10s"] == pytest.approx(fig["wall_s"] * 20, rel=1e-9)
    assert "warm-up" in r.stderr and "projected 10s" in r.stdout


def test_bench_records_cpu_threads_and_load_and_appends_its_history(tmp_path):
    """Each bench figure carries the run's CPU seconds and the load average around it (a busy machine
    and a slower code look the same in wall time alone), and with $WORKBENCH_BENCH_HISTORY one CSV
    row per figure is appended there."""
    import csv
    import os

    out, history = tmp_path / "bench.json", tmp_path / "bench.csv"
    env = {**os.environ, "WORKBENCH_BENCH_HISTORY": str(history)}
    for _ in range(2):
        r = subprocess.run([sys.executable, "-m", "workbench", "bench", "linear", "--end-time", "0.2", "--json", out],
                           capture_output=True, text=True, cwd=tmp_path, env=env)
        assert r.returncode == 0, r.stderr
    fig = json.loads(out.read_text())["figures"][0]
    assert fig["cpu_s"] > 0 and fig["load_before"] >= 0 and fig["load_after"] >= 0
    rows = list(csv.DictReader(history.open()))
    assert len(rows) == 2 and rows[0]["solver"] == "linear" and float(rows[1]["cpu_s"]) > 0
    assert "process cpu=" in r.stdout


def test_bench_history_defaults_to_the_records_folder_and_gains_new_columns(tmp_path):
    """Without $WORKBENCH_BENCH_HISTORY a bench still lands in the history (the records' folder,
    history/bench.csv), so that the next regression shows; a history written before a column was
    added is rewritten once with the new header, its old rows kept."""
    import csv
    import os

    from workbench.commands.bench import HISTORY_COLUMNS

    records = tmp_path / "records"
    history = records / "history" / "bench.csv"
    history.parent.mkdir(parents=True)
    old_columns = [c for c in HISTORY_COLUMNS if c not in ("startup_s", "run_cpu_s")]
    history.write_text(",".join(old_columns) + "\n" + ",".join("x" for _ in old_columns) + "\n")
    env = {k: v for k, v in os.environ.items() if k != "WORKBENCH_BENCH_HISTORY"}
    env["WORKBENCH_RECORDS"] = str(records)
    r = subprocess.run([sys.executable, "-m", "workbench", "bench", "linear", "--end-time", "0.2"],
                       capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(history.open()))
    assert tuple(rows[0].keys()) == HISTORY_COLUMNS
    assert rows[0]["solver"] == "x" and rows[0]["startup_s"] == ""
    assert len(rows) == 2 and rows[1]["solver"] == "linear"
    assert str(history) in r.stderr
