"""The thread count of the in-house solvers' parallel loops (workbench/threads.py)."""

from __future__ import annotations

import subprocess
import sys
import time

import numba
import pytest

from workbench.model.case import load_case
from workbench.errors import InputError
from workbench.execution.runner import run_case
from workbench.solvers.threads import ThreadGovernor, idle_cores


def test_fixed_thread_count_is_used_and_recorded(runs_root, monkeypatch):
    monkeypatch.setenv("WORKBENCH_THREADS", "1")
    case = load_case("case1").with_end_time(0.02)
    rec = run_case(case, "levelset", profile="quick", runs_root=runs_root, show_progress=False).record
    assert rec.meta["threads"] == 1
    assert rec.meta["thread_changes"] == [[0.0, 1]]  # fixed: never changed
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS  # restored for the next run


@pytest.mark.parametrize("value", ["0", "many", "1000"])
def test_bad_thread_count_names_the_variable_and_writes_nothing(value, runs_root, monkeypatch):
    monkeypatch.setenv("WORKBENCH_THREADS", value)
    case = load_case("case1").with_end_time(0.02)
    with pytest.raises(InputError, match="WORKBENCH_THREADS.*auto or an integer from 1 to"):
        run_case(case, "levelset", profile="quick", runs_root=runs_root, show_progress=False)
    assert not any(runs_root.rglob("meta.json"))


def test_idle_cores_counts_the_cores_other_work_leaves_free(monkeypatch):
    """From two CPU-time readings: busy share 0.5 of 4 cores -> 2 idle; fully busy -> still 1;
    unreadable -> all cores."""
    import workbench.solvers.threads as threads

    readings = iter([(0.0, 0.0), (100.0, 200.0)])
    monkeypatch.setattr(threads, "_cpu_times", lambda: next(readings))
    assert idle_cores(4, interval=0.0) == 2
    readings = iter([(0.0, 0.0), (400.0, 400.0)])
    monkeypatch.setattr(threads, "_cpu_times", lambda: next(readings))
    assert idle_cores(4, interval=0.0) == 1
    monkeypatch.setattr(threads, "_cpu_times", lambda: None)
    assert idle_cores(4, interval=0.0) == 4


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two cores")
def test_governor_gives_a_core_to_a_job_started_beside_the_run():
    cores = numba.config.NUMBA_NUM_THREADS
    gov = ThreadGovernor(cores, auto=True, interval=0.0)
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        gov.poll()  # restart the window with the hog running
        time.sleep(1.5)
        gov.poll()
        assert gov.threads < cores, gov.changes
        assert numba.get_num_threads() == gov.threads
    finally:
        hog.kill()
        hog.wait()
        numba.set_num_threads(cores)


def test_governor_counts_other_processes_not_its_own_threads(monkeypatch):
    """Machine busy time minus this process's CPU time: 4 cores, 10 s windows (fake samples)."""
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 4)
    set_to = []
    monkeypatch.setattr("workbench.solvers.threads.use_threads", set_to.append)
    samples = iter([
        (0.0, (0.0, 0.0), 0.0),
        (10.0, (40.0, 40.0), 40.0),  # all 4 cores busy, all of it ours: keep 4 (CPU seconds)
        (20.0, (80.0, 80.0), 60.0),  # 4 busy, 2 ours: 2 others -> 2 threads
        (30.0, (110.0, 120.0), 80.0),  # 3 busy, 2 ours: 1 other -> 3 threads
        (40.0, (140.0, 160.0), 110.0),  # 3 busy, all ours -> 4 threads
    ])
    gov = ThreadGovernor.__new__(ThreadGovernor)
    monkeypatch.setattr(gov, "_sample", lambda: next(samples), raising=False)
    ThreadGovernor.__init__(gov, 4, auto=True, interval=0.0)
    clock = iter([10.0, 20.0, 30.0, 40.0])
    monkeypatch.setattr("workbench.solvers.threads.time.perf_counter", lambda: next(clock) + 1e-9)
    for _ in range(4):
        gov.poll()
    assert set_to == [2, 3, 4]
    assert [n for _, n in gov.changes] == [4, 2, 3, 4]


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two cores")
def test_level_set_gives_the_same_bits_on_one_and_two_threads(tmp_path, monkeypatch):
    """The thread governor may change the thread count mid-run, so the parallel loops must not
    change the numbers: 2.8 s of case1 at 5 mm (past the first wall impact at 2.44 s, where the
    smallest difference grows) is bit-identical on one and on two threads. (A parallel sum in the
    water area made these runs differ from 2.44 s on.)"""
    case = load_case("case1").with_end_time(2.8)
    probes = []
    for n in ("1", "2"):
        monkeypatch.setenv("WORKBENCH_THREADS", n)
        rec = run_case(case, "levelset", {"resolution": 0.005}, runs_root=tmp_path / n,
                       show_progress=False).record
        assert rec.meta["threads"] == int(n)
        probes.append(rec.probes())
    assert probes[0].equals(probes[1])
    assert probes[0][["P1", "P2", "P3", "P4"]].to_numpy().max() > 1000.0  # impacts happened
