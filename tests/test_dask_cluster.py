"""The plan on Dask, with real processes on 127.0.0.1: a `dask scheduler` and two `dask worker`
processes (one thread each), `workbench validate --scheduler` and `--jobs 2` against the serial plan,
a worker killed mid-run, two clients on one run root."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workbench.execution.cluster import root_problem, run_on_worker
from workbench.execution.plan import RunTask
from workbench.model.case import load_case
from workbench.rundir.directory import find_runs


SOLVERS = ["linear", "levelset"]


class DaskCluster:
    """A scheduler and named workers, each a process of ours, stopped by its PID."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.procs: dict[str, subprocess.Popen] = {}
        scheduler_file = folder / "scheduler.json"
        self._start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(scheduler_file)])
        t0 = time.monotonic()
        while not scheduler_file.is_file():
            assert time.monotonic() - t0 < 60 and self.procs["scheduler"].poll() is None, self.log("scheduler")
            time.sleep(0.1)
        time.sleep(0.2)
        self.address = json.loads(scheduler_file.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")
        for name in ("w1", "w2"):
            self.start_worker(name)
        self.wait_for_workers(2)

    def _start(self, name: str, args: list[str]) -> None:
        log = open(self.folder / f"{name}.log", "w")
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=self.folder, stdout=log,
                                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def start_worker(self, name: str) -> None:
        self._start(name, ["worker", self.address, "--nthreads", "1", "--host", "127.0.0.1", "--no-nanny",
                           "--no-dashboard", "--name", name, "--local-directory", str(self.folder / name)])

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text()

    def workers(self) -> int:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            return len(client.scheduler_info()["workers"])

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(n, timeout=120)

    def worker_pids(self) -> dict[int, str]:
        return {p.pid: name for name, p in self.procs.items() if name != "scheduler" and p.poll() is None}

    def stop(self) -> None:
        for name, proc in reversed(list(self.procs.items())):
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs.values():
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = DaskCluster(tmp_path_factory.mktemp("dask"))
    yield c
    c.stop()


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory, short_case):
    """Two small case files and the serial plan's runs and report (the reference)."""
    folder = tmp_path_factory.mktemp("plan")
    cases = [short_case(folder, "small1", 0.5, "case1"), short_case(folder, "small2", 0.5, "case2")]
    r = validate_cli(folder, folder / "serial", cases)
    assert r.returncode == 0, r.stderr
    return folder, cases


def validate_cli(cwd: Path, out: Path, cases: list[Path], *extra, wait: bool = True, runs: Path | None = None):
    """`workbench validate` of the cases into ``out``/runs (or ``runs``) and ``out``/report."""
    cwd.mkdir(parents=True, exist_ok=True)
    args = [sys.executable, "-m", "workbench", "validate", "--cases", *map(str, cases), "--solvers", *SOLVERS,
            "--profile", "quick", "--no-verification", "--runs", str(runs or out / "runs"),
            "--report", str(out / "report"), *map(str, extra)]
    # its records (run costs, history) in its own folder, also from a module-scoped fixture
    env = {**os.environ, "WORKBENCH_RECORDS": str(cwd / "reports")}
    if wait:
        return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=600, env=env)
    proc = subprocess.Popen(args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    STARTED.append(proc)
    return proc


#: validate clients started in the background, stopped at the end of the module if still running
STARTED: list[subprocess.Popen] = []


@pytest.fixture(scope="module", autouse=True)
def _stop_clients():
    yield
    for proc in STARTED:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def run_files(root: Path) -> dict[str, bytes]:
    """Every run directory (relative path) -> its probes.csv bytes."""
    return {str(p.parent.relative_to(root)): p.read_bytes() for p in sorted(root.glob("*/*/probes.csv"))}


def figures(report: Path) -> dict:
    """metrics.json without what differs between two equal plans (when, where, how long)."""
    def strip(obj):
        if isinstance(obj, dict):
            return {k: strip(v) for k, v in obj.items()
                    if k not in ("generated", "run_dir", "wall_time_s", "git_commit", "finished", "started")}
        if isinstance(obj, list):
            return [strip(v) for v in obj]
        return obj
    return strip(json.loads((report / "metrics.json").read_text()))


def runs_of(report: Path) -> list[dict]:
    return json.loads((report / "validation_runs.json").read_text())["runs"]


def test_the_matrix_through_the_scheduler_gives_the_serial_runs(cluster, small_plan):
    folder, cases = small_plan
    r = validate_cli(folder, folder / "sched", cases, "--scheduler", cluster.address)
    assert r.returncode == 0, r.stderr
    serial, dask = run_files(folder / "serial" / "runs"), run_files(folder / "sched" / "runs")
    assert len(serial) == 4 and serial.keys() == dask.keys()
    assert all(serial[k] == dask[k] for k in serial)  # the same bytes
    assert figures(folder / "sched" / "report") == figures(folder / "serial" / "report")
    rows = runs_of(folder / "sched" / "report")
    assert [row["status"] for row in rows] == ["complete"] * 4
    assert all("127.0.0.1" in row["worker"] for row in rows)
    assert len({row["worker"] for row in rows}) == 2  # both workers took part
    assert f"on the Dask cluster {cluster.address}: 2 worker thread(s)" in r.stderr
    assert "validate: started small1/levelset (validation) on " in r.stderr and "[4/4]" in r.stderr


def test_jobs_2_gives_the_serial_report(small_plan):
    folder, cases = small_plan
    r = validate_cli(folder, folder / "jobs2", cases, "--jobs", 2)
    assert r.returncode == 0, r.stderr
    assert "on a local Dask cluster of 2 worker process(es)" in r.stderr
    assert figures(folder / "jobs2" / "report") == figures(folder / "serial" / "report")
    assert run_files(folder / "jobs2" / "runs") == run_files(folder / "serial" / "runs")


def test_a_worker_that_cannot_see_the_run_root_fails_its_task_naming_the_path(cluster, tmp_path, short_case):
    from distributed import Client

    task = RunTask(load_case(short_case(tmp_path, "unseen", 0.1)), "linear", {}, "quick")
    missing = tmp_path / "not-shared"
    assert "does not exist" in root_problem(missing, "abc")
    (tmp_path / "foreign").mkdir()
    with Client(cluster.address, timeout=30) as client:
        for root, text in ((missing, "does not exist on worker host"), (tmp_path / "foreign", "is not the client's")):
            result = client.submit(run_on_worker, task, str(root), False, "abc", "t", 0, pure=False).result()
            assert result.status == "failed" and str(root) in result.reason and text in result.reason
            assert "127.0.0.1" in result.worker
    assert not missing.exists()


def test_two_clients_on_one_run_root_compute_each_run_once(cluster, tmp_path, short_case):
    cases = [short_case(tmp_path, "both1", 1.0, "case1"), short_case(tmp_path, "both2", 1.0, "case2")]
    shared = tmp_path / "shared-runs"
    clients = [validate_cli(tmp_path / name, tmp_path / name, cases, "--scheduler", cluster.address, wait=False,
                            runs=shared) for name in ("a", "b")]
    outs = [c.communicate(timeout=600) for c in clients]
    assert [c.returncode for c in clients] == [0, 0], outs
    per_run: dict[str, list[str]] = {}
    for name in ("a", "b"):
        for row in runs_of(tmp_path / name / "report"):
            per_run.setdefault(row["run_dir"], []).append(row["status"])
    assert len(per_run) == 4
    assert all(sorted(s) == ["complete", "reused"] for s in per_run.values()), per_run
    assert len(find_runs(shared)) == 4 and not list(shared.glob("*/.*.partial"))


def test_a_worker_killed_mid_run_the_plan_still_completes(cluster, tmp_path, short_case):
    cases = [short_case(tmp_path, "victim", 3.0, "case1")]
    client = validate_cli(tmp_path, tmp_path / "out", cases, "--scheduler", cluster.address, wait=False)
    root = tmp_path / "out" / "runs"
    victim = None
    t0 = time.monotonic()
    while victim is None and time.monotonic() - t0 < 300 and client.poll() is None:
        for meta in root.glob("victim/.levelset-*.partial/meta.json"):
            try:
                pid = json.loads(meta.read_text())["pid"]
            except (OSError, ValueError, KeyError):
                continue
            if pid in cluster.worker_pids():
                victim = pid
        time.sleep(0.05)
    assert victim is not None, client.communicate()
    name = cluster.worker_pids()[victim]
    os.kill(victim, signal.SIGKILL)
    out, err = client.communicate(timeout=180)
    cluster.procs[name].wait(10)
    cluster.start_worker(name)  # the fixture's two workers again, for whoever comes next
    assert client.returncode == 0, err
    rows = runs_of(tmp_path / "out" / "report")
    assert [row["status"] for row in rows] == ["complete", "complete"]
    assert not list(root.glob("*/.*.partial"))  # the killed run's staging folder is gone
    runs = find_runs(root)
    assert len(runs) == 2
    levelset = next(r for r in runs if r.solver == "levelset")
    assert levelset.meta["took_over_lock_of"].split(" (since")[0].endswith(f"pid {victim}")
    assert levelset.meta["pid"] != victim
    assert (tmp_path / "out" / "report" / "index.html").is_file()
    cluster.wait_for_workers(2)


def test_the_client_shows_what_runs_where_and_an_eta_shared_among_the_workers(tmp_path, short_case):
    """No processes: the progress a client draws from its workers' events."""
    import io

    from workbench.execution.cluster import ClusterProgress
    from workbench.execution.plan import TaskResult

    case = load_case(short_case(tmp_path, "eta", 0.1))
    tasks = [RunTask(case, s, {}, "quick") for s in ("linear", "levelset", "mps")]
    out = io.StringIO()
    progress = ClusterProgress(tasks, [100.0, 300.0, None], out, status_every=0.0)
    progress.event((0.0, {"index": 1, "state": "started", "where": "hostA (tcp://10.0.0.1:1)"}))
    progress.event((0.0, {"index": 1, "state": "progress", "where": "hostA (tcp://10.0.0.1:1)", "sim_time": 0.05,
                          "end_time": 0.1, "remaining_s": 40.0}))
    progress.tick(workers=2)
    text = out.getvalue()
    assert "validate: started eta/levelset (validation) on hostA (tcp://10.0.0.1:1)" in text
    assert "0/3 done, 1 running on 2 worker(s), 2 queued" in text
    assert "eta/levelset on hostA (tcp://10.0.0.1:1) (t = 0.05/0.1 s, ETA 00:40)" in text
    # left: 100 s queued and ~40 s by the running run's own estimate: 70 s each on 2 workers, but
    # the queued run alone takes 100 s; mps has no cost
    eta, unknown = progress.plan.eta(progress.remaining_of)
    assert eta == pytest.approx(100.0, abs=1.0) and unknown == 1
    progress.expected[0] = 20.0
    assert progress.plan.eta(progress.remaining_of)[0] == pytest.approx(40.0, abs=1.0)
    progress.expected[0] = 200.0
    progress.expected[2] = 200.0
    assert progress.plan.eta(progress.remaining_of)[0] == pytest.approx(220.0, abs=1.0)  # (200 + 40 + 200) / 2
    progress.expected[0], progress.expected[2] = 100.0, None
    progress.finished(0, TaskResult(tasks[0], "complete", elapsed_s=50.0, worker="hostB (tcp://10.0.0.2:1)"))
    last = out.getvalue().splitlines()[-1]
    assert last.startswith("validate: [1/3] eta/linear (validation) complete in 00:50 on hostB (tcp://10.0.0.2:1)")
    # the finished run took half its expected time: what is left of it is a run's own estimate (40 s)
    assert progress.plan.speed == pytest.approx(0.5)
    assert "ETA 00:40 (+1 run(s) without a recorded cost)" in last


def test_the_expected_wall_time_on_workers_takes_the_longest_run_first():
    from workbench.execution.costs import expected_makespan

    costs = [3.0, 5.0, None, 3.0, 4.0, 3.0]
    assert expected_makespan(costs, 1) == 18.0
    # 5 | 4, then each 3 to the worker free first: 5+3 | 4+3+3
    assert expected_makespan(costs, 2) == 10.0
    assert expected_makespan(costs, 10) == 5.0 and expected_makespan([None], 2) == 0.0


def test_jobs_auto_is_one_worker_per_idle_core_and_no_cluster_for_one_run(monkeypatch):
    import workbench.solvers.threads as threads
    from workbench.errors import InputError
    from workbench.execution.cluster import AUTO, local_workers, parse_jobs

    assert parse_jobs("auto") == AUTO and parse_jobs(" Auto ") == AUTO and parse_jobs("3") == 3 and parse_jobs(2) == 2
    for bad in ("0", "-1", "two", "1.5", 0, True, 2.5):
        with pytest.raises(InputError) as err:
            parse_jobs(bad)
        assert "--jobs" in str(err.value) and "auto or an integer >= 1" in str(err.value)
    idle = {"n": 2}
    monkeypatch.setattr(threads, "idle_cores", lambda cores, interval=0.25: min(cores, idle["n"]))
    monkeypatch.setattr("workbench.execution.cluster.available_cores", lambda: 2)
    assert local_workers("auto", 40) == 2  # a quiet 2-core machine: two workers
    assert local_workers("auto", 1) == 1  # one run to make: in this process, no cluster
    assert local_workers(3, 1) == 3  # a number is taken as given
    idle["n"] = 1
    assert local_workers("auto", 40) == 1  # the other core is busy: one run after another here


def test_validate_says_where_its_runs_go_and_a_bad_jobs_is_one_line(tmp_path, short_case, monkeypatch, capsys):
    import workbench.solvers.threads as threads
    from workbench.commands.validate import validate

    case = short_case(tmp_path, "where", 0.1)
    monkeypatch.setattr(threads, "idle_cores", lambda cores, interval=0.25: cores)
    monkeypatch.setattr("workbench.execution.cluster.available_cores", lambda: 2)
    common = dict(cases=[str(case)], solvers=["linear"], runs_root=tmp_path / "runs", report_dir=tmp_path / "rep",
                  dry_run=True)
    assert validate(**common, jobs="auto") == 0
    assert ("on 2 local worker processes (--jobs auto: one per idle core; --jobs 1 runs them one after another "
            "here)") in capsys.readouterr().err
    assert validate(**common, jobs="auto", verification=False) == 0  # one run to make: no cluster for it
    assert "one run after another in this process (--jobs auto: one idle core or one run to make)" in \
        capsys.readouterr().err
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", "--cases", str(case), "--dry-run"],
                       capture_output=True, text=True, cwd=tmp_path, env={**os.environ, "WORKBENCH_JOBS": "many"})
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "$WORKBENCH_JOBS" in r.stderr and "auto or an integer >= 1" in r.stderr


def test_jobs_auto_on_two_idle_cores_runs_the_plan_on_a_local_cluster(small_plan, monkeypatch, capsys):
    """`--jobs auto` with two idle cores (the machine's measurement replaced, so that the test does
    not depend on the load): the plan goes to a local cluster of two workers and gives the serial
    plan's runs and report."""
    import workbench.solvers.threads as threads
    from workbench.commands.validate import validate

    folder, cases = small_plan
    monkeypatch.setattr(threads, "idle_cores", lambda cores, interval=0.25: cores)
    monkeypatch.setattr("workbench.execution.cluster.available_cores", lambda: 2)
    monkeypatch.setenv("WORKBENCH_RECORDS", str(folder / "reports"))
    out = folder / "auto"
    assert validate(cases=[str(c) for c in cases], solvers=SOLVERS, profile="quick", runs_root=out / "runs",
                    report_dir=out / "report", verification=False, jobs="auto") == 0
    err = capsys.readouterr().err
    assert "on 2 local worker processes (--jobs auto" in err and "on a local Dask cluster of 2 worker process(es)" in err
    assert figures(out / "report") == figures(folder / "serial" / "report")
    assert run_files(out / "runs") == run_files(folder / "serial" / "runs")
