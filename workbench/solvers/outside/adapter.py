"""The command adapter: an outside program, described in a TOML file, run as a solver of the workbench.

:func:`solver_class` turns a :class:`~.description.SolverDescription` into a
:class:`~workbench.solvers.base.Solver` subclass, so the runner, the plan, the comparison and the
report treat it like ours. Its ``run``:

1. writes ``input.json`` (:mod:`.contract`) into the run's staging folder and makes the output
   folder ``outside/``;
2. starts the command (placeholders filled in; no shell) in its own process group, with stdout
   read line by line: ``@progress t=...`` lines drive the usual progress line, ``@result ...`` gives
   the steps and counts, every other line goes to ``outside/stdout.log``; stderr goes to
   ``outside/stderr.log``;
3. stops the program's process group when the description's ``time_limit_s`` has passed;
4. on exit status 0 checks ``outside/probes.csv`` (columns, numbers, time range), the surface
   files and the optional ``centre_of_mass.csv`` (kept as the run's centre-of-mass table), resamples the probes onto the case's sample times and copies the snapshots.

Any failure (non-zero exit, signal, time limit, a missing, malformed or partial probes.csv) is a
:class:`~workbench.errors.SolverFailure` whose one-line message names the file and the problem and
ends with the last line of stderr; the tail of stderr goes to meta.json (``log_tail``). Nothing of
a failed program's probes is counted: the sampler stays empty.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

from workbench.errors import InputError, SolverFailure
from workbench.model.case import Case
from workbench.solvers.base import Solver, SolverResult, saturating_count
from workbench.solvers.settings import Setting, SettingTable

from .contract import CENTRE_OF_MASS_FILE, INPUT_FILE, PROBES_FILE, SNAPSHOT_FOLDER, OutputProblem, check_surfaces, \
    input_document, parse_progress_line, read_centre_of_mass, read_probes, write_input
from .description import PALETTE, SolverDescription

OUTPUT_FOLDER = "outside"
STDERR_TAIL_LINES = 20


class CommandSolver(Solver):
    """A solver that runs the program of its description (``described``); see the module docstring."""

    described: SolverDescription

    def check_case(self, case: Case) -> None:
        missing = self.described.missing_requirements()
        if missing:
            raise InputError(self.described.path, "requires",
                             f"solver {self.name} needs the Python module(s) {', '.join(missing)}, not installed",
                             self.described.install or f"pip install {' '.join(missing)}")

    def element_count(self, case: Case, settings: dict[str, Any]) -> int:
        values = {"water_area": case.water.area, "tank_length": case.tank.length, "tank_height": case.tank.height,
                  "tank_area": case.tank.length * case.tank.height, "end_time": case.run.end_time,
                  "probe_interval": case.run.probe_interval}
        values.update({k: v for k, v in settings.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})
        return saturating_count(self.described.count_elements(values))

    def command_line(self, input_file: Path, output: Path) -> list[str]:
        fill = {"input": str(input_file), "output": str(output), "solver_dir": str(self.described.folder),
                "python": sys.executable}
        return [arg.format(**fill) for arg in self.described.command]

    def run(self, case: Case, settings: dict[str, Any], run_dir, progress) -> SolverResult:
        d = self.described
        output = run_dir.path / OUTPUT_FOLDER
        output.mkdir(parents=True, exist_ok=True)
        input_file = run_dir.path / INPUT_FILE
        write_input(input_file, input_document(case, self.name, self.version, settings, d.motion_sample_rate_hz,
                                               output))
        argv = self.command_line(input_file, output)
        env = dict(os.environ)
        if "OMP_NUM_THREADS" not in env:
            from workbench.solvers.threads import thread_count

            env["OMP_NUM_THREADS"] = str(thread_count())
        stderr_tail: deque[str] = deque(maxlen=STDERR_TAIL_LINES)
        result: dict[str, int] = {}
        last_t = [None]
        t0 = time.perf_counter()
        try:
            proc = subprocess.Popen(argv, cwd=output, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True)
        except OSError as err:
            raise SolverFailure(f"{d.path}: command: {argv[0]} could not be started "
                                f"({err.strerror or type(err).__name__})") from None
        timed_out = threading.Event()

        def stop() -> None:
            timed_out.set()
            _kill_group(proc)

        timer = threading.Timer(d.time_limit_s, stop)
        timer.daemon = True

        def read_stderr() -> None:
            with open(output / "stderr.log", "w", encoding="utf-8") as log:
                for line in proc.stderr:
                    log.write(line)
                    if line.strip():
                        stderr_tail.append(line.rstrip("\n"))

        err_reader = threading.Thread(target=read_stderr, daemon=True)
        err_reader.start()
        timer.start()
        try:
            with open(output / "stdout.log", "w", encoding="utf-8") as log:
                for line in proc.stdout:
                    parsed = parse_progress_line(line)
                    if parsed is None:
                        log.write(line)
                    elif parsed[0] == "progress":
                        t, info = parsed[1]
                        last_t[0] = t
                        progress.update(min(max(t, 0.0), case.run.end_time), info)
                    else:
                        result.update(parsed[1])
            code = proc.wait()
        except BaseException:  # interrupted (Ctrl-C) or a bug here: the program must not outlive the run
            _kill_group(proc)
            raise
        finally:
            timer.cancel()
            err_reader.join(timeout=10)
        wall = time.perf_counter() - t0
        tail = "\n".join(stderr_tail)
        where = last_t[0]
        if timed_out.is_set():
            raise SolverFailure(f"{self.name}: stopped after its time limit of {d.time_limit_s:g} s "
                                f"(time_limit_s in {d.path}){_last_line(stderr_tail)}", time=where, log_tail=tail)
        if code != 0:
            how = f"killed by signal {-code}" if code < 0 else f"exited with status {code}"
            raise SolverFailure(f"{self.name}: the program {how}{_last_line(stderr_tail)}", time=where, log_tail=tail)
        shown_as = f"{OUTPUT_FOLDER}/{PROBES_FILE}"
        try:
            t, values = read_probes(output / PROBES_FILE, case, shown_as)
            surfaces = check_surfaces(output / SNAPSHOT_FOLDER, f"{OUTPUT_FOLDER}/{SNAPSHOT_FOLDER}")
            centre = read_centre_of_mass(output / CENTRE_OF_MASS_FILE, f"{OUTPUT_FOLDER}/{CENTRE_OF_MASS_FILE}")
        except OutputProblem as err:
            raise SolverFailure(f"{self.name}: {err}{_last_line(stderr_tail)}", time=where, log_tail=tail) from None
        run_dir.sampler.push_series(t, values)
        if centre is not None:
            from workbench.rundir.directory import CENTRE_OF_MASS_TABLE

            run_dir.write_table(CENTRE_OF_MASS_TABLE, centre)
        snapshots = output / SNAPSHOT_FOLDER
        if snapshots.is_dir():
            for f in sorted(snapshots.iterdir()):
                if f.is_file():
                    shutil.copy2(f, run_dir.snapshot_dir / f.name)
        steps = int(result.pop("steps", 0))
        return SolverResult(steps=steps, counts=result, resolution=settings.get("resolution"),
                            details={"command": list(d.command), "python": sys.executable, "exit_status": code, "program_wall_time_s": round(wall, 3),
                                     "program_rows": int(len(t)), "surfaces": len(surfaces),
                                     "description_file": str(d.path), "description_sha256": d.sha256})


def _last_line(tail: deque) -> str:
    if not tail:
        return "; stderr was empty"
    last = tail[-1].strip()
    return f"; stderr ends: {last[:200]}{'...' if len(last) > 200 else ''}"


def _kill_group(proc: subprocess.Popen) -> None:
    """Stop the program and whatever it started (its own process group, made for it at start)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def setting_table(described: SolverDescription) -> SettingTable:
    """The description's [settings] as the solver's declared settings: each one's type is its default's,
    its per-profile defaults from [profiles], its choices from [choices], its bounds from [ranges]."""
    declared = []
    for key, value in described.settings.items():
        kind = type(value)
        per_profile = {p: kind(changed[key]) for p, changed in described.profiles.items() if key in changed}
        default = {"default": value, **per_profile} if per_profile else value
        lo, hi = described.ranges.get(key, (None, None))
        declared.append(Setting(key, kind, default, described.settings_help.get(key, "(no help in the description file)"),
                                choices=described.choices.get(key, ()), minimum=lo, maximum=hi))
    return SettingTable(*declared)


def solver_class(described: SolverDescription, colour_index: int = 0) -> type[CommandSolver]:
    """A Solver subclass for one description (it carries ``described``, by which the registry's scan of
    the built-in packages tells it from ours and leaves it to :mod:`.sources`)."""
    attrs = {
        "described": described,
        "name": described.name,
        # the description file's hash is part of the version: an edited command or default is a new run key
        "version": f"{described.version}+{described.sha256[:8]}",
        "description": described.description or f"outside program ({described.path.name})",
        "settings": setting_table(described),
        "plan_order": described.plan_order,
        "report_order": described.report_order,
        "reference_rank": described.reference_rank,
        "colour": described.colour or PALETTE[colour_index % len(PALETTE)],
        "line_style": described.line_style,
        "max_elements": described.max_elements,
        "element_name": described.element_name,
        "element_setting": "resolution" if "resolution" in described.settings else next(
            (k for k, v in described.settings.items() if isinstance(v, int) and not isinstance(v, bool)), "resolution"),
        "__module__": __name__,
    }
    return type(f"Described_{described.name.replace('-', '_').replace('.', '_')}", (CommandSolver,), attrs)
