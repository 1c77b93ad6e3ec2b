"""Run locks: one process at a time per run key, waiters reuse the run, a dead owner's lock is taken over."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from workbench.execution.locks import LockOwner, RunLock, lock_path
from workbench.execution.runner import run_case
from workbench.model.case import load_case
from workbench.rundir.directory import find_runs

ROOT = Path(__file__).parents[1]

HOLDER = textwrap.dedent("""
    import sys, time
    from workbench.execution.locks import RunLock
    lock = RunLock(sys.argv[1], poll=0.05)
    lock.acquire()
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
    lock.release()
""")


def _holder(lock: Path, seconds: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(lock), str(seconds)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_process_waits_for_the_lock_and_sees_its_owner(tmp_path):
    lock = tmp_path / ".run.lock"
    holder = _holder(lock, 1.5)
    owner = LockOwner.parse(lock.read_text())
    assert owner.pid == holder.pid and owner.on_this_host() and owner.alive_here()
    t0 = time.monotonic()
    with RunLock(lock, poll=0.05) as mine:
        waited = time.monotonic() - t0
        assert mine.waited_for.pid == holder.pid and mine.taken_over is None
        assert LockOwner.parse(lock.read_text()).pid == os.getpid()
    assert waited > 0.5  # it did wait for the holder to let go
    assert holder.wait(10) == 0 and not lock.exists()


def test_the_lock_of_a_killed_owner_is_taken_over(tmp_path):
    """Also while the killed owner is a zombie (its parent, here this test, has not reaped it yet)."""
    lock = tmp_path / ".run.lock"
    holder = _holder(lock, 60)
    holder.send_signal(signal.SIGKILL)
    t0 = time.monotonic()
    while Path(f"/proc/{holder.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
        assert time.monotonic() - t0 < 10
        time.sleep(0.01)
    with RunLock(lock, poll=0.05) as mine:
        assert mine.taken_over.pid == holder.pid
        assert mine.waited_for is None
    holder.wait(10)


def test_a_reused_pid_does_not_hold_a_lock(tmp_path):
    """Our own pid, but a process that started at another time: its owner is dead."""
    lock = tmp_path / ".run.lock"
    me = LockOwner.me()
    lock.write_text(LockOwner(me.host, me.boot_id, me.pid, "1", "feed", me.since).text())
    with RunLock(lock, poll=0.05) as mine:
        assert mine.taken_over.token == "feed"


def test_another_host_s_lock_is_taken_over_only_when_its_heartbeat_stops(tmp_path):
    lock = tmp_path / ".run.lock"
    lock.write_text(LockOwner("elsewhere", "b00t", 4242, "7", "cafe", "2026-01-01T00:00:00+00:00").text())
    stop = threading.Event()

    def heartbeat():
        while not stop.wait(0.1):
            os.utime(lock)

    beat = threading.Thread(target=heartbeat, daemon=True)
    beat.start()
    with pytest.raises(TimeoutError, match="elsewhere pid 4242"):
        RunLock(lock, stale_after=0.6, poll=0.05).acquire(timeout=1.5)  # alive: never taken over
    stop.set()
    beat.join()
    t0 = time.monotonic()
    with RunLock(lock, stale_after=0.6, poll=0.05) as mine:
        assert mine.taken_over.host == "elsewhere"
    assert 0.5 < time.monotonic() - t0 < 5.0


def test_the_holder_s_heartbeat_moves_the_lock_file(tmp_path):
    lock = tmp_path / ".run.lock"
    with RunLock(lock, heartbeat=0.1):
        first = lock.stat().st_mtime_ns
        time.sleep(0.5)
        assert lock.stat().st_mtime_ns > first


def test_waiters_on_a_dead_lock_take_it_one_at_a_time(tmp_path):
    """Four threads find a dead owner's lock: it is broken once, and they hold it one after another."""
    lock = tmp_path / ".run.lock"
    me = LockOwner.me()
    lock.write_text(LockOwner(me.host, me.boot_id, 999999999, "1", "dead", me.since).text())
    inside, most, takeovers = [0], [0], []
    guard = threading.Lock()

    def worker():
        with RunLock(lock, poll=0.01) as mine:
            with guard:
                inside[0] += 1
                most[0] = max(most[0], inside[0])
            time.sleep(0.1)
            with guard:
                inside[0] -= 1
            if mine.taken_over is not None:
                takeovers.append(mine.taken_over.token)

    threads = [threading.Thread(target=worker) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert most[0] == 1 and takeovers == ["dead"] and not lock.exists()


def _wb(*args, cwd):
    return subprocess.Popen([sys.executable, "-m", "workbench", *map(str, args)], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _staging_meta(root: Path, timeout: float = 120.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        for meta in root.glob("*/.*.partial/meta.json"):
            try:
                return json.loads(meta.read_text())
            except (OSError, ValueError):
                pass
        time.sleep(0.05)
    raise AssertionError(f"no run started under {root}")


def test_a_run_killed_midway_is_taken_over_and_its_staging_folder_discarded(tmp_path, short_case):
    case_file = short_case(tmp_path, "killed", 3.0)
    root = tmp_path / "runs"
    proc = _wb("run", case_file, "--solver", "levelset", "--profile", "quick", "--runs", root, "--quiet", cwd=tmp_path)
    meta = _staging_meta(root)
    assert meta["pid"] == proc.pid and meta["status"] == "running"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    staging = next(root.glob("killed/.*.partial"))
    assert lock_path(root / "killed" / staging.name[1:-len(".partial")]).exists()
    assert find_runs(root, complete_only=False) == []  # a staging folder is never a run
    outcome = run_case(load_case(case_file), "levelset", profile="quick", runs_root=root, show_progress=False)
    assert not outcome.reused and outcome.record.complete
    assert outcome.record.meta["took_over_lock_of"].startswith(f"{meta['host']} pid {proc.pid} ")
    assert not staging.exists() and not lock_path(outcome.path).exists()
    assert [r.path for r in find_runs(root)] == [outcome.path]


def test_two_runs_of_one_key_at_once_compute_it_once(tmp_path, short_case):
    case_file = short_case(tmp_path, "twice", 2.0)
    root = tmp_path / "runs"
    procs = [_wb("run", case_file, "--solver", "levelset", "--profile", "quick", "--runs", root, cwd=tmp_path)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    paths = {out.strip() for out, _ in outs}
    assert len(paths) == 1
    run = find_runs(root)
    assert len(run) == 1 and run[0].meta["pid"] in [p.pid for p in procs]
    reusers = [err for _, err in outs if "reusing complete run" in err]
    assert len(reusers) == 1  # the other one computed it
    if "waiting for the run" not in reusers[0]:
        # it found the run complete before it looked for the lock: the runs did not overlap
        pytest.skip("the two processes did not overlap on this machine")
