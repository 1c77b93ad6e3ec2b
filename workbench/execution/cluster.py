"""The plan on Dask: each run a task on a ``distributed`` worker, the results gathered by the client.

``workbench validate --jobs N`` starts a :class:`distributed.LocalCluster` of N worker processes
(one thread each) on this machine; ``--scheduler ADDRESS`` connects to an existing cluster (``dask
scheduler`` / ``dask worker``, or dask-jobqueue). Dask places the tasks, moves a task whose worker
died to another worker, and reports back; this module adds what the workbench needs around it:

- one task = one :func:`workbench.execution.plan.run_task` (which never raises); the worker checks
  first that it sees the client's run root (a marker file the client wrote there), else the task
  fails with a message naming the path: the run root must be on storage that the client and every
  worker see, at the same path;
- a worker's ``cores`` resource (``dask worker --resources cores=8``; a LocalCluster gives each
  worker its share of this machine's cores) caps how many cores a run on it may take: interFoam's
  ``processes = 0`` (the idle cores) is resolved on the worker, within that cap
  (``$WORKBENCH_CORES``); the in-house solvers' thread governor takes the cores other runs leave
  idle, as in a serial plan;
- progress on the client: a line when a run starts (case, solver, worker), one when it ends (the
  serial plan's line, with the worker), and every ``STATUS_EVERY_S`` the runs going on (simulated
  time, their own ETA) with the plan's ETA: the recorded costs (or the runs' own estimates) shared
  among the workers;
- longest first: a task's Dask priority is its expected wall time (unknown counts as long), so
  the long runs do not start last;
- runs in flight that share a run root with other clients are kept apart by the run locks
  (:mod:`.locks`); Dask's task keys carry a per-client token, so two clients' equal tasks are two
  tasks, and the lock makes the second one wait and reuse the run.
"""

from __future__ import annotations

import logging
import math
import os
import platform
import re
import sys
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, TextIO

from workbench.errors import InputError
from workbench.rundir.directory import default_runs_root
from workbench.solvers.foam.execute import CORES_ENV, available_cores

from .costs import expected_makespan
from .plan import PlanProgress, RunTask, TaskResult, run_task
from .progress import format_seconds

#: ``--jobs auto``: one local worker per idle core. Not the default (``--jobs`` is 1, one run after
#: another in the command's process, unless ``$WORKBENCH_JOBS`` says otherwise): measured on this
#: 2-core machine the quick plan took 12:49 serial and 11:19 with two workers (docs/cluster.md)
AUTO = "auto"
JOBS_ENV = "WORKBENCH_JOBS"
STATUS_EVERY_S = 30.0
#: a running run tells its client how far it is at most this often
PROGRESS_EVERY_S = 2.0
CONNECT_TIMEOUT_S = 20.0
MARKER_PREFIX = ".workbench-client-"
ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc|ws|wss)://\S+$")


def default_jobs() -> str:
    """What ``--jobs`` is when it is not given: ``$WORKBENCH_JOBS``, else 1."""
    return os.environ.get(JOBS_ENV, "").strip() or "1"


def parse_jobs(value: int | str, key: str = "--jobs") -> int | str:
    """``--jobs`` as given: ``auto`` or a number of worker processes >= 1; anything else is a one-line
    user error naming the key (``$WORKBENCH_JOBS`` where the value came from there)."""
    if isinstance(value, str) and value.strip().lower() == AUTO:
        return AUTO
    try:
        jobs = int(value)
    except (TypeError, ValueError):
        jobs = 0
    if isinstance(value, bool) or jobs < 1 or (isinstance(value, float) and value != jobs):
        raise InputError(None, key, f"{value!r} is not a number of worker processes", "auto or an integer >= 1")
    return jobs


def local_workers(jobs: int | str, runs_to_make: int) -> int:
    """The local worker processes of ``jobs``: N as given, or for ``auto`` one per idle core (the
    cores that other work leaves idle now, :func:`workbench.solvers.threads.idle_cores`), no more than
    the runs to make. 1 means no cluster: the runs one after another in this process.

    What it is for: a machine with more cores than one run uses. The quick profile's in-house runs
    stay on one thread (a second one costs more than it saves below ~4 000 particles, docs/mps.md),
    so a serial plan leaves the other cores idle while they run; interFoam's runs, on the other
    hand, take the idle cores as MPI ranks in a serial plan and only one core each on a worker
    (docs/cluster.md, "One machine")."""
    jobs = parse_jobs(jobs)
    if jobs != AUTO:
        return jobs
    if runs_to_make < 2:
        return 1
    from workbench.solvers.threads import idle_cores

    return max(1, min(idle_cores(available_cores()), runs_to_make))


# --------------------------------------------------------------------------------------------
# on the worker
# --------------------------------------------------------------------------------------------


def root_problem(root: Path, token: str) -> str | None:
    """Why this process cannot use the client's run root ``root`` (None: it can)."""
    host = platform.node()
    share = ("the run root must be on storage that the client and every worker see, at the same path "
             "(docs/cluster.md)")
    if not root.is_dir():
        return f"the run root {root} does not exist on worker host {host}: {share}"
    marker = root / f"{MARKER_PREFIX}{token}"
    try:
        seen = marker.read_text(encoding="utf-8").strip()
    except OSError:
        seen = None
    if seen != token:
        return (f"the run root {root} on worker host {host} is not the client's (its marker {marker.name} is "
                f"missing): {share}")
    return None


def _worker_cores(worker) -> int | None:
    state = getattr(worker, "state", worker)
    resources = getattr(state, "total_resources", None) or getattr(worker, "total_resources", None) or {}
    value = resources.get("cores")
    return max(1, int(value)) if value else None


def run_on_worker(task: RunTask, root: str, force: bool, token: str, topic: str, index: int) -> TaskResult:
    """The Dask task: one run, with its start, progress and lock waits told to the client."""
    from distributed import get_worker

    worker = get_worker()
    where = f"{platform.node()} ({worker.address})"

    def tell(state: str, **info: Any) -> None:
        try:
            worker.log_event(topic, {"index": index, "state": state, "where": where, "pid": os.getpid(), **info})
        except Exception:  # progress is a courtesy: never fail a run over it
            pass

    problem = root_problem(Path(root), token)
    if problem is not None:
        return TaskResult(task, "failed", reason=problem, worker=where)
    cores = _worker_cores(worker)
    saved = os.environ.get(CORES_ENV)
    if cores is not None:
        os.environ[CORES_ENV] = str(cores)
    tell("started")
    last = [0.0]

    def observe(progress) -> None:
        now = time.monotonic()
        if now - last[0] < PROGRESS_EVERY_S:
            return
        last[0] = now
        tell("progress", sim_time=progress.sim_time, end_time=progress.end_time, remaining_s=progress.remaining_s())

    def waiting(owner) -> None:
        tell("waiting", owner=owner.describe() if owner is not None else "an unknown owner")

    try:
        result = run_task(task, Path(root), force, show_progress=False, observer=observe, on_wait=waiting)
    except OSError as err:  # e.g. the run root is read-only here
        result = TaskResult(task, "failed", reason=f"{type(err).__name__}: {err} (on worker host {platform.node()})")
    finally:
        if cores is not None:
            if saved is None:
                os.environ.pop(CORES_ENV, None)
            else:
                os.environ[CORES_ENV] = saved
    result.worker = where
    return result


# --------------------------------------------------------------------------------------------
# on the client
# --------------------------------------------------------------------------------------------


def check_scheduler_address(address: str) -> None:
    if ADDRESS.match(address) or Path(address).is_file():
        return
    raise InputError(None, "--scheduler", f"{address!r} is not a scheduler address",
                     "tcp://HOST:PORT as `dask scheduler` prints it, or the path of a scheduler file")


@contextmanager
def dask_client(jobs: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: of a new LocalCluster of ``jobs`` workers, or of ``scheduler``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency of the package
        raise InputError(None, "--jobs/--scheduler", "needs the `distributed` package", "pip install distributed")
    if scheduler:
        check_scheduler_address(scheduler)
        try:
            if ADDRESS.match(scheduler):
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            else:
                client = Client(scheduler_file=scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as err:
            raise InputError(None, "--scheduler", f"cannot reach the Dask scheduler {scheduler}: {err}",
                             "the address of a running `dask scheduler`") from None
        try:
            yield client
        finally:
            client.close()
        return
    share = max(1, available_cores() // max(jobs or 1, 1))
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, resources={"cores": share}, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class ClusterProgress:
    """What the client shows: starts, finishes (the serial plan's line), the runs going on, the ETA."""

    def __init__(self, tasks: list[RunTask], expected: list[float | None], stream: TextIO,
                 status_every: float = STATUS_EVERY_S, command: str = "validate"):
        self.tasks = tasks
        self.command = command  # the calling command: every line's prefix
        self.expected = expected
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.status_every = 1.0 if self.tty else status_every
        self.plan = PlanProgress(expected, stream, command=command)
        self.running: dict[int, dict[str, Any]] = {}
        self._lock = threading.Lock()
        self._last_status = time.monotonic()
        self._line_open = False

    # events arrive on the client's event-loop thread
    def event(self, event) -> None:
        _, msg = event
        index = msg.get("index")
        if not isinstance(index, int) or not 0 <= index < len(self.tasks):
            return
        with self._lock:
            info = self.running.setdefault(index, {"since": time.monotonic()})
            info.update(msg, received=time.monotonic())
            if msg["state"] == "started":
                info["since"] = time.monotonic()
                info["announce"] = True

    def remaining_of(self, index: int) -> float | None:
        info = self.running.get(index)
        if info is None:
            return None
        now = time.monotonic()
        own = info.get("remaining_s")
        if isinstance(own, (int, float)) and math.isfinite(own):
            return max(own - (now - info["received"]), 0.0)
        exp = self.expected[index]
        if exp is None:
            return None
        return max(exp * self.plan.speed - (now - info["since"]), 0.0)

    def _write(self, text: str) -> None:
        if self._line_open:
            self.stream.write("\r\033[K")
            self._line_open = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def tick(self, workers: int) -> None:
        """Called every fraction of a second by the client's loop: start lines and the status line."""
        self.plan.workers = max(workers, 1)
        with self._lock:
            starts = [(i, dict(info)) for i, info in self.running.items() if info.pop("announce", False)]
        for i, info in sorted(starts):
            task = self.tasks[i]
            self._write(f"{self.command}: started {task.label} ({task.purpose}) on {info.get('where', '?')}")
        if time.monotonic() - self._last_status < self.status_every:
            return
        self._last_status = time.monotonic()
        text = self.status_line(workers)
        if self.tty:
            self.stream.write("\r\033[K" + text[:200])
            self.stream.flush()
            self._line_open = True
        else:
            self._write(text)

    def status_line(self, workers: int) -> str:
        with self._lock:
            running = sorted(self.running.items())
        parts = []
        for i, info in running:
            task = self.tasks[i]
            if info.get("state") == "waiting":
                what = f"waiting for the run {info.get('owner', '?')} is building"
            elif "sim_time" in info:
                own = self.remaining_of(i)
                what = (f"t = {info['sim_time']:.3g}/{info['end_time']:g} s, ETA "
                        f"{format_seconds(own) if own is not None else '--:--'}")
            else:
                what = "starting"
            parts.append(f"{task.label} on {info.get('where', '?')} ({what})")
        done = self.plan.done
        queued = len(self.tasks) - done - len(running)
        eta, unknown = self.plan.eta(self.remaining_of)
        tail = f" (+{unknown} run(s) without a recorded cost)" if unknown else ""
        elapsed = time.perf_counter() - self.plan.start
        return (f"{self.command}: {done}/{len(self.tasks)} done, {len(running)} running on {workers} worker(s), {queued} "
                f"queued; elapsed {format_seconds(elapsed)}, ETA {format_seconds(eta)}{tail}"
                + ("; running: " + "; ".join(parts) if parts else ""))

    def finished(self, index: int, result: TaskResult) -> None:
        self.tick(self.plan.workers)  # its start line first, if it has not been shown
        with self._lock:
            self.running.pop(index, None)
        if self._line_open:
            self.stream.write("\r\033[K")
            self._line_open = False
        self.plan.finished(index, result, where=result.worker, remaining_of=self.remaining_of)


def _workers(client) -> int:
    try:
        return sum(int(w.get("nthreads", 1)) for w in client.scheduler_info()["workers"].values())
    except Exception:
        return 1


def execute_on_cluster(tasks: list[RunTask], runs_root: Path | None = None, force: bool = False,
                       expected: list[float | None] | None = None,
                       on_result: Callable[[int, TaskResult], None] | None = None, *, jobs: int | None = None,
                       scheduler: str | None = None, stream: TextIO | None = None,
                       status_every: float = STATUS_EVERY_S, command: str = "validate") -> list[TaskResult]:
    """Run the tasks on Dask workers; the results in plan order (``on_result`` as each one ends).
    ``command`` (the calling command's name) begins every line it writes."""
    stream = stream or sys.stderr
    expected = expected or [None] * len(tasks)
    root = Path(runs_root if runs_root is not None else default_runs_root()).resolve()
    token = uuid.uuid4().hex
    topic = f"workbench-{token}"
    progress = ClusterProgress(tasks, expected, stream, status_every, command)
    results: dict[int, TaskResult] = {}
    with dask_client(jobs, scheduler) as client:  # a scheduler it cannot reach: nothing is written
        root.mkdir(parents=True, exist_ok=True)
        marker = root / f"{MARKER_PREFIX}{token}"
        marker.write_text(token + "\n", encoding="utf-8")
        try:
            if scheduler:
                stream.write(f"{command}: on the Dask cluster {scheduler}: {_workers(client)} worker thread(s); "
                             f"run root {root}\n")
            else:
                stream.write(f"{command}: on a local Dask cluster of {jobs} worker process(es)\n")
            workers = _workers(client) or jobs or 1
            stream.write(f"{command}: expected wall time on {workers} worker(s), longest run first: "
                         f"{format_seconds(expected_makespan(expected, workers))} from recorded costs\n")
            stream.flush()
            client.subscribe_topic(topic, progress.event)
            futures = {}
            for i, task in enumerate(tasks):
                exp = expected[i]
                priority = int(exp) if exp is not None else 10**9  # unknown counts as long: start it early
                # one task group for every run ("workbench-run"): Dask learns how long a run takes, and
                # a plan larger than twice the worker threads is queued on the scheduler, each run
                # going to the next free worker, longest first (a group per case and solver made
                # each group "unknown, 0.5 s" and left a worker idle beside a queue of 26 runs)
                key = f"workbench-run-{token}-{i}"
                futures[client.submit(run_on_worker, task, str(root), force, token, topic, i, key=key,
                                      priority=priority, pure=False)] = i
            pending = dict(futures)
            warned = False
            t0 = time.monotonic()
            while pending:
                for future in [f for f in pending if f.done()]:
                    i = pending.pop(future)
                    result = _result_of(future, tasks[i])
                    results[i] = result
                    progress.finished(i, result)
                    if on_result is not None:
                        on_result(i, result)
                workers = _workers(client)
                if workers == 0 and not warned and time.monotonic() - t0 > 10:
                    stream.write(f"{command}: the scheduler has no workers yet; waiting (start `dask worker "
                                 f"{scheduler}`)\n")
                    stream.flush()
                    warned = True
                progress.tick(workers)
                time.sleep(0.2)
            client.unsubscribe_topic(topic)
        finally:
            marker.unlink(missing_ok=True)
    return [results[i] for i in range(len(tasks))]


def _result_of(future, task: RunTask) -> TaskResult:
    """The task's TaskResult; a task Dask itself could not finish (its workers kept dying) is failed."""
    try:
        return future.result()
    except Exception as err:
        return TaskResult(task, "failed", reason=f"the Dask task failed: {type(err).__name__}: {err}")


__all__ = ["execute_on_cluster", "dask_client", "run_on_worker", "root_problem", "check_scheduler_address",
           "CORES_ENV"]
