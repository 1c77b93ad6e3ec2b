"""How many threads the compiled (numba ``prange``) loops of the in-house solvers use.

Why this exists: numba's parallel loops end in a barrier, so every parallel region waits for its
slowest thread. When another job holds a core (an interFoam run beside a level-set run), one of our
threads keeps losing that core for a scheduler time slice, and each of the tens of regions per step
stalls on it: a level-set run of case2 beside one serial interFoam process took 732 s on two
threads and 209 s with the governor below (case1 alone on the quiet machine: 165 s). Using only the
cores other processes leave idle avoids it.

``WORKBENCH_THREADS`` = N fixes the count; unset or ``auto`` counts the cores that are idle at the
start of the run (from two samples of /proc/stat 0.25 s apart; all cores where that is unreadable)
and, while the run goes on, every few seconds of wall time the cores that other processes keep busy
(:class:`ThreadGovernor`: the machine's busy time minus this process's own CPU time), so that a job
started beside a run takes a thread from it, and gives it back when it ends.
"""

from __future__ import annotations

import os
import time

import numpy as np
import psutil

from workbench.errors import InputError

ENV = "WORKBENCH_THREADS"


def _cpu_times() -> tuple[float, float] | None:
    """(busy, total) CPU seconds summed over all CPUs, or None where the system does not say.

    psutil instead of our own /proc/stat parser (measured: 85 against 96 us a call, the same
    figures on Linux), because it also answers on macOS and Windows; it is already installed
    with Dask's distributed."""
    try:
        times = psutil.cpu_times()
    except (OSError, RuntimeError, NotImplementedError):
        return None
    total = sum(times)
    idle = times.idle + getattr(times, "iowait", 0.0)
    return total - idle, total


def idle_cores(cores: int, interval: float = 0.25) -> int:
    """The number of cores not busy with other work, at least 1 (all of them if it cannot tell)."""
    first = _cpu_times()
    if first is None:
        return cores
    time.sleep(interval)
    second = _cpu_times()
    if second is None or second[1] <= first[1]:
        return cores
    busy_share = (second[0] - first[0]) / (second[1] - first[1])
    return max(1, min(cores, int(round(cores * (1.0 - busy_share)))))


def is_auto(requested: str | None = None) -> bool:
    value = requested if requested is not None else os.environ.get(ENV, "auto")
    return value.strip().lower() in ("", "auto")


def thread_count(requested: str | None = None) -> int:
    """The thread count for a run: ``requested`` (or $WORKBENCH_THREADS) as an integer, or auto."""
    import numba

    cores = int(numba.config.NUMBA_NUM_THREADS)
    value = (requested if requested is not None else os.environ.get(ENV, "auto")).strip().lower()
    if is_auto(value):
        return idle_cores(cores)
    try:
        n = int(value)
    except ValueError:
        n = 0
    if not 1 <= n <= cores:
        raise InputError(f"${ENV}", "threads", f"{value!r} is not a thread count",
                         f"auto or an integer from 1 to {cores} (this machine's cores)")
    return n


def use_threads(n: int) -> None:
    """Set the numba thread count for the loops that follow."""
    import numba

    numba.set_num_threads(n)


class ThreadGovernor:
    """Re-sets the thread count during a run from the cores other processes use (auto mode only).

    ``poll`` is cheap (two small reads) and does nothing until ``interval`` s of wall time have
    passed since the last look. ``changes`` lists (wall s since start, threads) for meta.json.
    """

    def __init__(self, threads: int, auto: bool, interval: float = 3.0):
        import numba

        self.cores = int(numba.config.NUMBA_NUM_THREADS)
        self.threads = threads
        self.auto = auto
        self.interval = interval
        self.t0 = time.perf_counter()
        self.changes: list[tuple[float, int]] = [(0.0, threads)]
        self._mark = self._sample()

    def _sample(self):
        return time.perf_counter(), _cpu_times(), time.process_time()

    def poll(self) -> None:
        if not self.auto:
            return
        now = time.perf_counter()
        if now - self._mark[0] < self.interval:
            return
        mark = self._sample()
        (w0, c0, p0), (w1, c1, p1) = self._mark, mark
        self._mark = mark
        if c0 is None or c1 is None or w1 <= w0:
            return
        busy_cores = (c1[0] - c0[0]) / (w1 - w0)  # CPU seconds per wall second
        own_cores = (p1 - p0) / (w1 - w0)
        others = max(0.0, busy_cores - own_cores)
        n = int(np.clip(round(self.cores - others), 1, self.cores))
        if n != self.threads:
            self.threads = n
            use_threads(n)
            self.changes.append((round(now - self.t0, 1), n))
