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
from workbench.solvers.threads import ThreadGovernor, ThreadTrial, idle_cores, threads_held_longest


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
    ThreadGovernor.__init__(gov, 4, auto=True, interval=0.0, trials=False)  # the idle cores only
    clock = iter([10.0, 20.0, 30.0, 40.0])
    monkeypatch.setattr("workbench.solvers.threads.time.perf_counter", lambda: next(clock) + 1e-9)
    for _ in range(4):
        gov.poll()
    assert set_to == [2, 3, 4]
    assert [n for _, n in gov.changes] == [4, 2, 3, 4]


def _trial_with_step_times(trial: ThreadTrial, seconds_per_step: dict[int, float]) -> int:
    """Drive a trial with a fake clock whose steps take ``seconds_per_step[threads]``; its choice."""
    now = 0.0
    for _ in range(10_000):
        now += seconds_per_step[trial.threads]
        chosen = trial.step(now)
        if chosen is not None:
            return chosen
    raise AssertionError("the trial never ended")


@pytest.mark.parametrize("many_ms, one_ms, expected", [
    (11.1, 1.9, 1),  # the level set's quick grid on this machine: two threads 5.8x slower
    (6.2, 7.5, 2),  # mps-enhanced at 6 mm: two threads 17 % faster
    (7.0, 7.5, 1),  # 7 % faster: not worth the second core (margin 10 %)
    (5.0, 5.0, 1),  # the same: one thread
])
def test_thread_trial_keeps_the_faster_count_and_more_threads_only_when_they_pay(many_ms, one_ms, expected):
    trial = ThreadTrial(2, phase_steps=5, phase_seconds=0.25)
    assert trial.threads == 2  # the idle cores first, then one, in turn
    assert _trial_with_step_times(trial, {2: many_ms / 1000, 1: one_ms / 1000}) == expected
    summary = trial.summary()
    assert summary["chosen"] == expected
    assert summary["ms_per_step"] == pytest.approx([many_ms, one_ms], rel=1e-6)
    assert [len(v) for v in trial.seconds_per_step.values()] == [2, 2]  # two phases each


def test_thread_trial_phases_need_both_steps_and_wall_time():
    """A phase lasts at least phase_steps steps and phase_seconds: 1 ms steps -> 250 steps a phase."""
    trial = ThreadTrial(2, phase_steps=5, phase_seconds=0.25)
    now, steps = 0.0, 0
    while trial.phase == 0:
        now += 0.001
        steps += 1
        trial.step(now)
    assert 250 <= steps <= 252


def test_governor_trial_sets_the_counts_in_turn_and_keeps_the_choice(monkeypatch):
    """With two idle cores the governor runs a trial on the run's own steps (fake clock: a step takes
    11 ms on two threads, 2 ms on one), then keeps one thread until the retrial time."""
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)
    monkeypatch.setattr("workbench.solvers.threads.use_threads", lambda n: None)
    gov = ThreadGovernor(2, auto=True, interval=1e9, retrial_seconds=100.0, skip_steps=2)
    clock = [0.0]
    monkeypatch.setattr("workbench.solvers.threads.time.perf_counter", lambda: clock[0])
    seen = []
    for _ in range(2000):
        clock[0] += 0.011 if gov.threads == 2 else 0.002
        gov.poll()
        seen.append(gov.threads)
    assert len(gov.trials) == 1
    assert gov.trials[0][1]["chosen"] == 1
    assert gov.threads == 1 and seen[-1] == 1
    assert [n for _, n in gov.changes] == [2, 1, 2, 1]  # the trial's phases, then its choice held
    clock[0] += 100.0  # past the retrial time: a new trial starts with the idle cores
    gov.poll()
    assert gov.trial is not None and gov.threads == 2


def test_thread_count_held_longest():
    assert threads_held_longest([(0.0, 2), (0.8, 1), (1.1, 2), (1.3, 1)], 20.0) == 1
    assert threads_held_longest([(0.0, 2), (0.8, 1), (1.1, 2), (1.3, 1), (1.6, 2)], 9.0) == 2
    assert threads_held_longest([(0.0, 1)], 0.0) == 1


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
