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

In auto mode the governor also measures whether the threads pay (:class:`ThreadTrial`): more
threads are not always faster. Under the passive OpenMP wait policy (``solvers/__init__.py``) each
parallel region wakes the sleeping threads, and on this 2-core virtual machine that costs more
than a small region saves: measured 2026-12-23 (quiet machine, one run each in turn), the level set
took 2.3-2.7 s on one thread and 9.6-10.2 s on two for 5 s of case1 at 20 mm (1 800 cells), 1.8-2.4
against 4.4-4.9 s for 1 s at 5 mm (28 800 cells); the MPS schemes were 15-25 % faster on one thread
at 12 and 9 mm (1 900 and 3 000 particles), about even at 7.5 mm (4 000) and ~10 % slower on one
at 6 mm (5 800). Where the break-even lies depends on the machine (its cores, its virtualisation) and on
the solver, so it is measured on the run's own steps, not set by a size rule: the idle cores
against one thread, in turn, a few tenths of a second each, the faster kept for a while and then
measured again. The results do not depend on the thread count (tests/test_threads.py), only the
wall time does.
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


def threads_held_longest(changes: list[tuple[float, int]], wall: float) -> int:
    """The thread count in force for the most wall time of a run, from its (wall s, threads) changes."""
    held: dict[int, float] = {}
    for (start, n), (end, _) in zip(changes, [*changes[1:], (max(wall, changes[-1][0]), 0)]):
        held[n] = held.get(n, 0.0) + max(end - start, 0.0)
    return max(held, key=lambda n: (held[n], -n))


def use_threads(n: int) -> None:
    """Set the numba thread count for the loops that follow."""
    import numba

    numba.set_num_threads(n)


class ThreadTrial:
    """Which of two thread counts makes a run's steps faster, measured on the steps themselves.

    Four phases in turn, ``many`` threads, one, ``many``, one (the pairing keeps the comparison fair
    when the flow, and with it the cost of a step, drifts), each at least ``phase_steps`` steps and
    ``phase_seconds`` of wall time. ``many`` is kept only if its wall time a step is below
    ``1 - margin`` times one thread's: a second thread that saves less than that is not worth the
    core it takes from the other work of a shared machine. :meth:`step` is called after every step
    with the clock; it returns the chosen count once, at the end of the last phase.
    """

    def __init__(self, many: int, phase_steps: int = 5, phase_seconds: float = 0.25, margin: float = 0.1):
        self.many = many
        self.order = (many, 1, many, 1)
        self.phase_steps, self.phase_seconds, self.margin = phase_steps, phase_seconds, margin
        self.phase = 0
        self._start: float | None = None
        self._steps = 0
        self.seconds_per_step: dict[int, list[float]] = {many: [], 1: []}

    @property
    def threads(self) -> int:
        """The thread count of the phase going on."""
        return self.order[min(self.phase, len(self.order) - 1)]

    def step(self, now: float) -> int | None:
        if self._start is None:  # the clock starts at the first step under this phase's count
            self._start, self._steps = now, 0
            return None
        self._steps += 1
        elapsed = now - self._start
        if self._steps < self.phase_steps or elapsed < self.phase_seconds:
            return None
        self.seconds_per_step[self.threads].append(elapsed / self._steps)
        self.phase += 1
        self._start = None
        if self.phase < len(self.order):
            return None
        return self.chosen()

    def chosen(self) -> int:
        many = float(np.mean(self.seconds_per_step[self.many]))
        one = float(np.mean(self.seconds_per_step[1]))
        return self.many if many < (1.0 - self.margin) * one else 1

    def summary(self) -> dict:
        """The trial's figures for meta.json: ms a step under each count, and the choice."""
        return {"threads": [self.many, 1],
                "ms_per_step": [round(1000.0 * float(np.mean(self.seconds_per_step[n])), 3) for n in (self.many, 1)],
                "chosen": self.chosen()}


class ThreadGovernor:
    """Re-sets the thread count during a run from the cores other processes use (auto mode only),
    and uses them only where they make the steps faster (:class:`ThreadTrial`).

    ``poll`` is called after every step; it is cheap (a clock read; two small reads every
    ``interval`` s of wall time). The cores others leave idle are looked at every ``interval`` s.
    With two or more of them a trial measures them against one thread (``trials``); its choice holds
    for ``retrial_seconds`` of wall time (the flow, and with it a step's cost, changes during a run),
    or until the idle cores change. ``changes`` lists (wall s since start, threads) for meta.json,
    ``trials`` each trial's (wall s at its end, figures).
    """

    def __init__(self, threads: int, auto: bool, interval: float = 3.0, trials: bool = True,
                 retrial_seconds: float = 30.0, skip_steps: int = 2):
        import numba

        self.cores = int(numba.config.NUMBA_NUM_THREADS)
        self.threads = threads
        self.auto = auto
        self.interval = interval
        self.t0 = time.perf_counter()
        self.changes: list[tuple[float, int]] = [(0.0, threads)]
        self._mark = self._sample()
        #: the cores other processes leave idle (the most threads a run may use now)
        self.idle = threads
        self.use_trials = trials
        self.retrial_seconds = retrial_seconds
        self._skip = skip_steps  # the first steps (caches warming) are not measured
        self.trial: ThreadTrial | None = None
        self.choice: int | None = None  # the last trial's answer, for these idle cores
        self._next_trial = 0.0
        self.trials: list[tuple[float, dict]] = []

    def _sample(self):
        return time.perf_counter(), _cpu_times(), time.process_time()

    def _set(self, n: int, now: float) -> None:
        if n != self.threads:
            self.threads = n
            use_threads(n)
            self.changes.append((round(now - self.t0, 1), n))

    def poll(self) -> None:
        if not self.auto:
            return
        now = time.perf_counter()
        if now - self._mark[0] >= self.interval:
            self._look_at_the_machine(now)
        if not self.use_trials:
            return
        if self._skip > 0:
            self._skip -= 1
            return
        if self.trial is None and self.idle >= 2 and (self.choice is None or now >= self._next_trial):
            self.trial = ThreadTrial(self.idle)
        if self.trial is not None:
            self._set(self.trial.threads, now)
            chosen = self.trial.step(now)
            if chosen is not None:
                self.trials.append((round(now - self.t0, 1), self.trial.summary()))
                self.trial, self.choice = None, chosen
                self._next_trial = now + self.retrial_seconds
            self._set(self.trial.threads if self.trial is not None else min(self.choice, self.idle), now)

    def _look_at_the_machine(self, now: float) -> None:
        """The cores other processes keep busy over the last window; a change of the idle cores
        ends a trial going on (its figures would mix two machines) and the last choice."""
        mark = self._sample()
        (w0, c0, p0), (w1, c1, p1) = self._mark, mark
        self._mark = mark
        if c0 is None or c1 is None or w1 <= w0:
            return
        busy_cores = (c1[0] - c0[0]) / (w1 - w0)  # CPU seconds per wall second
        own_cores = (p1 - p0) / (w1 - w0)
        others = max(0.0, busy_cores - own_cores)
        n = int(np.clip(round(self.cores - others), 1, self.cores))
        if n != self.idle:
            self.idle = n
            self.trial, self.choice = None, None
        if self.trial is None:
            self._set(min(self.choice, n) if self.choice is not None else n, now)
