"""Outside solvers (docs/outside-solvers.md): the command adapter, imported results and plugins.

The outside programs here are small scripts that do not import the workbench: the documented
example (docs/examples/outside/quasi_static.py) and, written per test, a failing, a hanging and two
lying programs. Each failure must be a failed run with a one-line reason naming the problem.
"""

from __future__ import annotations

import os
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.commands.cli import main
from workbench.errors import InputError, RunFailed
from workbench.execution.runner import run_case
from workbench.model.case import load_case
from workbench.solvers.outside.contract import BODY_FORCE_FORMULA, load_input
from workbench.solvers.outside.description import load_description
from workbench.rundir.directory import RunRecord, find_runs
from workbench.solvers import registry

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "docs" / "examples" / "outside"


@pytest.fixture(autouse=True)
def solver_dirs():
    """A clean WORKBENCH_SOLVER_DIRS for every test here (``--solver-dir`` and ``--solver FILE.toml`` add to
    it); the variable and the table are restored afterwards."""
    before = os.environ.pop("WORKBENCH_SOLVER_DIRS", None)
    registry.refresh()
    yield lambda *paths: registry.use_solver_files(paths)
    os.environ.pop("WORKBENCH_SOLVER_DIRS", None)
    if before is not None:
        os.environ["WORKBENCH_SOLVER_DIRS"] = before
    registry.refresh()


def describe(folder: Path, name: str, script: str, *, time_limit: float = 60, settings: str = "") -> Path:
    """A solver description and its program (Python source) in ``folder``."""
    (folder / f"{name}.py").write_text(textwrap.dedent(script))
    toml = folder / f"{name}.toml"
    toml.write_text(textwrap.dedent(f"""\
        name = "{name}"
        version = "0.1"
        command = ["{{python}}", "{{solver_dir}}/{name}.py", "{{input}}", "{{output}}"]
        time_limit_s = {time_limit}
        [settings]
        {settings}
        [workbench]
        plan = false
        """))
    return toml


HONEST_PREFIX = """
import csv, json, math, os, sys
job = json.load(open(sys.argv[1]))
out = sys.argv[2]
names = [p["name"] for p in job["probes"]]
"""


def write_rows(columns: str, t_end: str) -> str:
    return HONEST_PREFIX + f"""
cols = {columns}
n = int(round({t_end} / job["probe_interval"])) + 1
with open(os.path.join(out, "probes.csv"), "w") as fh:
    fh.write(",".join(cols) + "\\n")
    for k in range(n):
        fh.write(",".join([str(k * job["probe_interval"])] + ["1000.0"] * (len(cols) - 1)) + "\\n")
"""


def test_the_example_program_runs_through_the_adapter_into_a_report(solver_dirs, tmp_path):
    assert "import workbench" not in (EXAMPLE / "quasi_static.py").read_text()
    assert "from workbench" not in (EXAMPLE / "quasi_static.py").read_text()
    solver_dirs(EXAMPLE)
    assert "quasi-static" in registry.solver_names()
    case = load_case("case1").with_end_time(1.0)
    outcome = run_case(case, "quasi-static", profile="quick", runs_root=tmp_path / "runs", show_progress=False)
    rec = outcome.record
    assert rec.complete and rec.meta["solver"] == "quasi-static"
    df = rec.probes()
    assert list(df.columns) == ["t", "P1", "P2", "P3", "P4"] and len(df) == 1001
    # at rest at t = 0: rho g (h - y) at P1 (y = 0.02 m, h = 0.12 m)
    assert df["P1"].iloc[0] == pytest.approx(998.2 * 9.81 * 0.10, rel=1e-6)
    # the sway's acceleration tilts the apparent gravity: the left and right walls differ in time
    assert (df["P1"] - df["P3"]).abs().max() > 50.0
    # the JSON input holds the motion as lab pose and as body force, at the stated rate
    job = load_input(rec.path / "input.json")
    assert job["motion"]["sample_rate_hz"] == 1000 and job["motion"]["body_force"]["formula"] == BODY_FORCE_FORMULA
    assert len(job["motion"]["t"]) == 1001 and job["motion"]["lab_pose"]["x"][0] == 0.0
    assert job["settings"] == {"output_every": 2}  # the quick profile's value of the description file
    assert rec.meta["steps"] == 501 and rec.meta["counts"] == {"probe_rows": 501}
    from workbench.report import build_report

    res = build_report([case], tmp_path / "report", runs_root=tmp_path / "runs", profile="quick",
                       history_dir=tmp_path / "h", baseline_dir=tmp_path / "b", record=False)
    html = res.html.read_text()
    assert "quasi-static" in html
    assert "quasi-static" in res.metrics[0]["runs"]


def test_a_set_option_is_checked_against_the_description_types(solver_dirs, tmp_path, capsys):
    solver_dirs(EXAMPLE)
    case = load_case("case1").with_end_time(0.1)
    with pytest.raises(InputError, match="must be an integer"):
        run_case(case, "quasi-static", {"output_every": 1.5}, runs_root=tmp_path / "runs", show_progress=False)
    code = main(["--solver-dir", str(EXAMPLE), "run", "case1", "--solver", "quasi-static", "--end-time", "0.1",
                 "--set", "no_such=1", "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "has no setting 'no_such'" in err and "output_every" in err
    assert not (tmp_path / "runs").exists()


def test_a_description_file_path_is_a_solver_and_doctor_and_the_plan_show_it(solver_dirs, tmp_path, capsys):
    code = main(["run", "case1", "--solver", str(EXAMPLE / "quasi_static.toml"), "--end-time", "0.05", "--quiet",
                 "--runs", str(tmp_path / "runs")])
    assert code == 0
    assert [r.solver for r in find_runs(tmp_path / "runs")] == ["quasi-static"]
    capsys.readouterr()
    assert main(["--solver-dir", str(EXAMPLE), "doctor"]) == 0
    out = capsys.readouterr().out
    assert "quasi-static" in out and f"from description {EXAMPLE / 'quasi_static.toml'}" in out
    assert main(["--solver-dir", str(EXAMPLE), "validate", "--cases", "case1", "--solvers", "quasi-static",
                 "--dry-run", "--no-verification", "--runs", str(tmp_path / "runs")]) == 0
    plan = capsys.readouterr().err
    assert "case1" in plan and "quasi-static" in plan


def _failed(toml: Path, tmp_path: Path, end_time: float = 0.2) -> tuple[str, RunRecord]:
    case = load_case("case1").with_end_time(end_time)
    with pytest.raises(RunFailed) as info:
        run_case(case, str(toml), runs_root=tmp_path / "runs", show_progress=False)
    message = str(info.value)
    assert "\n" not in message
    rec = RunRecord(info.value.run_dir)
    assert rec.status == "failed"
    assert len(rec.probes()) == 0  # nothing half-counted
    assert find_runs(tmp_path / "runs") == []  # no complete run
    return message, rec


def test_a_failing_program_is_a_failed_run_with_its_stderr(solver_dirs, tmp_path):
    toml = describe(tmp_path, "crashing", """
        import sys
        print("reading the input", file=sys.stderr)
        print("boom: the mesher cannot fill this tank", file=sys.stderr)
        sys.exit(3)
        """)
    message, rec = _failed(toml, tmp_path)
    assert "crashing: the program exited with status 3" in message
    assert "stderr ends: boom: the mesher cannot fill this tank" in message
    assert "reading the input" in rec.meta["log_tail"]


def test_a_hanging_program_is_stopped_at_its_time_limit(solver_dirs, tmp_path):
    pid_file = tmp_path / "pid"
    toml = describe(tmp_path, "hanging", f"""
        import os, sys, time
        open({str(pid_file)!r}, "w").write(str(os.getpid()))
        print("@progress t=0.01 starting", flush=True)
        print("waiting forever", file=sys.stderr, flush=True)
        time.sleep(300)
        """, time_limit=1.5)
    t0 = time.perf_counter()
    message, rec = _failed(toml, tmp_path)
    assert time.perf_counter() - t0 < 30
    assert "stopped after its time limit of 1.5 s" in message and "stderr ends: waiting forever" in message
    assert rec.meta["failed_time"] == pytest.approx(0.01)
    pid = int(pid_file.read_text())
    with pytest.raises(ProcessLookupError):  # the program is gone, not left running
        for _ in range(50):
            os.kill(pid, 0)
            time.sleep(0.1)


def test_a_program_with_wrong_columns_is_a_failed_run(solver_dirs, tmp_path):
    toml = describe(tmp_path, "wrongcols", write_rows('["t", "P1", "P2", "P3", "P9"]', 'job["end_time"]'))
    message, _ = _failed(toml, tmp_path)
    assert "outside/probes.csv: columns do not match the case's probes: missing P4; unexpected P9" in message


def test_a_program_with_a_short_record_is_a_failed_run(solver_dirs, tmp_path):
    toml = describe(tmp_path, "short", write_rows('["t"] + names', '0.5 * job["end_time"]'))
    message, _ = _failed(toml, tmp_path)
    assert "outside/probes.csv: ends at t = 0.1 s, before the case's last sample time 0.2 s" in message
    assert "partial record" in message


def test_a_program_with_a_non_number_or_no_probes_file_is_a_failed_run(solver_dirs, tmp_path):
    toml = describe(tmp_path, "nan", HONEST_PREFIX + """
        with open(os.path.join(out, "probes.csv"), "w") as fh:
            fh.write(",".join(["t"] + names) + "\\n")
            fh.write(",".join(["0"] + ["1.0"] * len(names)) + "\\n")
            fh.write(",".join(["0.2"] + ["nan"] + ["1.0"] * (len(names) - 1)) + "\\n")
        """.replace("\n        ", "\n"))
    message, _ = _failed(toml, tmp_path)
    assert "outside/probes.csv: column P1, data row 2: not finite" in message
    toml = describe(tmp_path, "silent", "print('done')\n")
    message, _ = _failed(toml, tmp_path)
    assert "outside/probes.csv: not written" in message and "stderr was empty" in message


@pytest.mark.parametrize("line, problem", [
    ('command = ["{python}", "{input}"]', "command: never names the output folder"),
    ('command = ["{python}", "{input}", "{out}"]', "unknown placeholder {out}"),
    ('command = "python run.py"', "command: must be a non-empty list of strings"),
])
def test_a_bad_description_is_one_line_naming_the_key(tmp_path, line, problem, capsys):
    toml = tmp_path / "bad.toml"
    toml.write_text(f'name = "bad"\nversion = "1"\ntime_limit_s = 10\n{line}\n')
    with pytest.raises(InputError, match=problem.replace("{", r"\{").replace("}", r"\}")):
        load_description(toml)
    code = main(["run", "case1", "--solver", str(toml), "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(toml) in err
    assert not (tmp_path / "runs").exists()


def test_a_description_with_a_wrongly_typed_profile_value_is_refused(tmp_path):
    toml = tmp_path / "typed.toml"
    toml.write_text('name = "typed"\nversion = "1"\ntime_limit_s = 10\ncommand = ["{python}", "{input}", '
                    '"{output}"]\n[settings]\nlayers = 3\n[profiles.quick]\nlayers = 2.5\n')
    with pytest.raises(InputError, match=r"profiles\.quick\.layers: has type float, the default in \[settings\] is int"):
        load_description(toml)


# --------------------------------------------------------------------------------------------
# imported results
# --------------------------------------------------------------------------------------------


def _probe_table(case, t_end: float, columns=None) -> pd.DataFrame:
    t = np.arange(0.0, t_end + 1e-9, 0.002)
    cols = columns or case.probe_names
    return pd.DataFrame({"t": t, **{c: 900.0 + 100.0 * np.sin(7.0 * t + i) for i, c in enumerate(cols)}})


def test_an_imported_run_is_compared_in_a_report(tmp_path, capsys):
    case = load_case("case1").with_end_time(2.0)
    runs = tmp_path / "runs"
    run_case(case, "linear", profile="quick", runs_root=runs, show_progress=False)
    csv = tmp_path / "cluster_probes.csv"
    _probe_table(case, 2.0).to_csv(csv, index=False)
    code = main(["import", "case1", "--end-time", "2", "--solver", "starccm", "--probes", str(csv),
                 "--note", "STAR-CCM+ 2302, 0.5 mm mesh", "--profile", "quick", "--runs", str(runs)])
    assert code == 0
    path = Path(capsys.readouterr().out.strip())
    rec = RunRecord(path)
    assert rec.complete and rec.solver == "starccm"
    prov = rec.meta["imported"]
    import hashlib

    assert prov["sha256"] == hashlib.sha256(csv.read_bytes()).hexdigest()
    assert prov["note"] == "STAR-CCM+ 2302, 0.5 mm mesh" and prov["imported_at"].startswith("20")
    df = rec.probes()
    assert len(df) == 2001 and df["P1"].iloc[1] == pytest.approx(900.0 + 100.0 * np.sin(0.007), abs=0.05)
    from workbench.report import build_report

    res = build_report([case], tmp_path / "report", runs_root=runs, profile="quick", history_dir=tmp_path / "h",
                       baseline_dir=tmp_path / "b", record=False)
    html = res.html.read_text()
    assert "starccm (imported)" in html
    p1 = res.metrics[0]["probes"]["P1"]
    # compared like any run: here against the linear solution, the reference of a case without experiment
    assert "linear" in p1["reference"] and "starccm" in p1["solvers"]
    assert np.isfinite(p1["solvers"]["starccm"]["summary"]["correlation"])


def test_an_import_names_every_problem_on_its_own_line_and_writes_nothing(tmp_path, capsys):
    case = load_case("case1").with_end_time(2.0)
    csv = tmp_path / "bad.csv"
    _probe_table(case, 1.0, ["P1", "P2", "P3", "P9"]).to_csv(csv, index=False)
    code = main(["import", "case1", "--end-time", "2", "--solver", "starccm", "--probes", str(csv),
                 "--runs", str(tmp_path / "runs")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 2
    assert "columns do not match the case's probes: missing P4; unexpected P9" in lines[0]
    assert "ends at t = 1 s, before the case's last sample time 2 s" in lines[1]
    assert not (tmp_path / "runs").exists()
    code = main(["import", "case1", "--end-time", "2", "--solver", "levelset", "--probes", str(csv),
                 "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "levelset is a solver of the workbench" in err and "levelset-imported" in err


# --------------------------------------------------------------------------------------------
# plugins (entry points of the group workbench.solvers)
# --------------------------------------------------------------------------------------------


@pytest.fixture
def plugin_site(tmp_path, solver_dirs):
    """A folder on sys.path for a fake installed distribution; the table is rebuilt without it afterwards."""
    import importlib

    site = tmp_path / "site"
    site.mkdir()
    sys.path.insert(0, str(site))
    importlib.invalidate_caches()
    yield site
    sys.path.remove(str(site))
    sys.modules.pop("fake_plugin_solver", None)
    registry.refresh()


def test_a_plugin_is_in_the_table_with_its_origin_and_a_broken_one_is_one_line(plugin_site, tmp_path, capsys):
    site = plugin_site
    dist = site / "fake_sloshing_plugin-2.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-sloshing-plugin\nVersion: 2.1\n")
    (dist / "entry_points.txt").write_text("[workbench.solvers]\nflatline = fake_plugin_solver:FlatLine\n"
                                           "broken = fake_plugin_missing_module:Nothing\n")
    (site / "fake_plugin_solver.py").write_text(textwrap.dedent("""
        from workbench.solvers.base import Solver, SolverResult
        from workbench.solvers.settings import SettingTable

        class FlatLine(Solver):
            name = "flatline"
            description = "a plugin solver that writes the hydrostatic pressure"
            plan_order = None

            settings = SettingTable.from_defaults({"level": 0.12})

            def run(self, case, settings, run_dir, progress):
                g = case.fluid.density * case.gravity
                values = [g * max(settings["level"] - p.y, 0.0) for p in case.probes]
                for t in run_dir.sampler.times:
                    run_dir.sampler.push(t, values)
                return SolverResult(steps=1)
        """))
    registry.refresh()
    table = registry.solver_table()
    assert table["flatline"].origin == "plugin flatline = fake_plugin_solver:FlatLine (fake-sloshing-plugin 2.1)"
    errors = registry.load_errors()
    broken = [k for k in errors if k.startswith("plugin broken")]
    assert broken and "could not be imported: ModuleNotFoundError" in errors[broken[0]]
    assert main(["doctor"]) == 0
    out = capsys.readouterr().out
    assert "from plugin flatline = fake_plugin_solver:FlatLine (fake-sloshing-plugin 2.1)" in out
    line = [ln for ln in out.splitlines() if "plugin broken" in ln]
    assert len(line) == 1 and "could not be loaded" in line[0]
    rec = run_case(load_case("case1").with_end_time(0.05), "flatline", runs_root=tmp_path / "runs",
                   show_progress=False).record
    assert rec.complete and rec.probes()["P1"].iloc[0] == pytest.approx(998.2 * 9.81 * 0.10)


# --------------------------------------------------------------------------------------------
# PySPH, the first outside solver (workbench/solvers/outside/descriptions/pysph.toml)
# --------------------------------------------------------------------------------------------


def test_pysph_is_available_or_doctor_says_how_to_install_it():
    registry.refresh()
    if "pysph" in registry.solver_names():
        assert registry.solver_table()["pysph"].origin.endswith("workbench/solvers/outside/descriptions/pysph.toml")
        return
    why = registry.unavailable_solvers()["pysph"]
    assert "not installed" in why and "pip install '.[pysph]'" in why
    with pytest.raises(InputError, match=r"pip install '\.\[pysph\]'"):
        registry.get_solver("pysph")


def test_without_its_modules_an_outside_solver_is_listed_with_how_to_install_it(monkeypatch, capsys, tmp_path):
    from workbench.solvers.outside.description import SolverDescription

    real = SolverDescription.missing_requirements
    monkeypatch.setattr(SolverDescription, "missing_requirements",
                        lambda self: ["pysph"] if self.name == "pysph" else real(self))
    registry.refresh()
    assert "pysph" not in registry.solver_names() and "pysph" not in registry.plan_solvers()
    assert main(["doctor"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("pysph")]
    assert len(line) == 1 and "not available: needs the Python module(s) pysph, not installed" in line[0]
    assert "to install: pip install '.[pysph]'" in line[0]
    assert main(["validate", "--cases", "case1", "--solvers", "linear", "--dry-run", "--no-verification",
                 "--runs", str(tmp_path / "runs")]) == 0
    assert "validate: pysph is not in the plan: needs the Python module(s) pysph" in capsys.readouterr().err
    assert main(["run", "case1", "--solver", "pysph", "--runs", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install '.[pysph]'" in err
    registry.refresh()


@pytest.mark.skipif(os.environ.get("WORKBENCH_REQUIRE_PYSPH") != "1" and not __import__("importlib").util.find_spec(
    "pysph"), reason="PySPH is not installed (pip install '.[pysph]')")
def test_pysph_runs_the_dam_break_verification_check_end_to_end(tmp_path):
    """The verification check as validate runs it: PySPH at the check's spacing (a x 2a column, 30 particles
    across), the surge front at the four measured instants of Martin & Moyce (1952) within 10 %.
    Measured here: largest error 1.9 % (Z = 1.20, 1.50, 2.33, 3.04 against 1.22, 1.47, 2.29, 3.00), about a
    minute of wall time including PySPH's first compilation."""
    registry.refresh()
    from workbench.execution.plan import run_task
    from workbench.verification import verification_rows, verification_tasks

    task = next(t for t in verification_tasks(["pysph"], "default") if t.purpose == "verification:dam_break")
    result = run_task(task, tmp_path / "runs", show_progress=False)
    assert result.status == "complete", result.reason
    row = verification_rows([result])[0]
    assert row["passed"] and row["value"] < 5.0, row
    rec = RunRecord(result.run_dir)
    assert rec.meta["counts"]["fluid_particles"] == 30 * 60 and rec.meta["steps"] > 1000
    assert len(rec.snapshot_files("surface_t*.csv")) == 4
    com = rec.centre_of_mass()  # the program's centre_of_mass.csv, kept as the run's table
    assert com is not None and com["x_m"].iloc[-1] > com["x_m"].iloc[0] + 0.02  # the column has collapsed


def test_the_documented_body_force_formula_gives_the_motion_modules_force_for_a_roll():
    """An outside program that follows the formula of the JSON input feels exactly what our solvers feel:
    spheric10's measured roll (Euler, centrifugal and Coriolis terms all non-zero)."""
    from workbench.model.motion import TankMotion
    from workbench.solvers.outside.contract import input_document

    case = load_case("spheric10").with_end_time(3.0)
    job = input_document(case, "x", "1", {}, 1000.0, Path("/tmp"))
    m, bf = job["motion"], job["motion"]["body_force"]
    motion = TankMotion.from_case(case)
    rng = np.random.default_rng(4)
    for k in rng.integers(0, m["count"], 20):
        t = m["t"][k]
        r, v = rng.uniform([0, 0], [0.9, 0.5]), rng.uniform(-1, 1, 2)
        s = r - np.array(m["pivot"])
        fx0, fy0, om, al = bf["fx0"][k], bf["fy0"][k], bf["omega"][k], bf["alpha"][k]
        documented = np.array([fx0 + al * s[1] + om**2 * s[0] + 2 * om * v[1],
                               fy0 - al * s[0] + om**2 * s[1] - 2 * om * v[0]])
        np.testing.assert_allclose(documented, motion.body_force(r, t, v), rtol=1e-12, atol=1e-12)
    assert max(abs(a) for a in bf["alpha"]) > 0.1 and max(abs(w) for w in bf["omega"]) > 0.1
    for ex in job["body_force_examples"]:
        np.testing.assert_allclose(ex["force"], motion.body_force(np.array(ex["point"]), ex["t"],
                                                                  np.array(ex["velocity"])), rtol=1e-12)
