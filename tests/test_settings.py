"""Solver settings declared once (workbench/solvers/settings.py): the table gives the defaults, the
typing and bounds of --set, `workbench settings` and the docs' tables."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from workbench.commands.settings import docs_tables, generated_table, settings_listing
from workbench.errors import InputError
from workbench.model.case import load_case
from workbench.solvers.registry import get_solver, solver_names
from workbench.solvers.settings import Setting, SettingTable, choice, fraction, integer, number, positive

ROOT = Path(__file__).resolve().parents[1]


def test_a_setting_types_and_bounds_its_value():
    s = number("cfl", 0.5, "Courant number", minimum=0.0, maximum=1.0, minimum_open=True)
    assert s.coerce(1) == 1.0 and isinstance(s.coerce(1), float)
    for bad, says in ((True, "must be a number, got True"), ("x", "must be a number"), (float("nan"), "finite")):
        with pytest.raises(InputError, match=says):
            s.coerce(bad)
    s.check(1.0)
    with pytest.raises(InputError, match=r"--set cfl: must be in \(0, 1\], got 0.0 \(allowed: 0 < value <= 1\)"):
        s.check(0.0)
    n = integer("layers", 1, "layers", minimum=1)
    with pytest.raises(InputError, match="must be an integer, got 1.5"):
        n.coerce(1.5)
    with pytest.raises(InputError, match=r"must be >= 1, got 0 \(allowed: an integer >= 1\)"):
        n.check(0)
    c = choice("kernel", "a", ("a", "b"), "kernel")
    with pytest.raises(InputError, match=r"--set kernel: unknown value 'c' \(allowed: a \| b\)"):
        c.check("c")
    assert positive("dt", 1e-3, "step").allowed() == "a number > 0"
    assert fraction("gamma", 0.01, "blend").allowed() == "0 <= value <= 1"


def test_a_table_refuses_a_setting_declared_twice_and_an_unknown_override():
    with pytest.raises(TypeError, match="declared twice"):
        SettingTable(positive("a", 1.0, "a"), positive("a", 2.0, "a"))
    table = SettingTable(positive("a", 1.0, "a"))
    with pytest.raises(InputError, match=r"--set 'b': solver x has no setting 'b' \(allowed: a\)"):
        table.apply({"a": 1.0}, {"b": 2}, "x")
    assert table.with_defaults(a=3.0).defaults(None, "default") == {"a": 3.0}
    assert SettingTable(Setting("r", float, {"default": 1.0, "quick": 2.0}, "r")).defaults(None, "quick") == {"r": 2.0}


CASES = ("case1", "spheric10")


@pytest.mark.parametrize("name", solver_names())
def test_every_solver_declares_each_of_its_settings_with_help(name):
    solver = get_solver(name)
    assert len(solver.settings) > 0
    for s in solver.settings:
        assert s.help and s.help != "(no help given)", s.name
    for case_name in CASES:
        case = load_case(case_name)
        for profile in ("default", "quick"):
            defaults = solver.default_settings(case, profile)
            assert list(defaults) == solver.settings.names()
            for s in solver.settings:  # every default keeps its own declaration
                assert s.coerce(defaults[s.name]) == defaults[s.name]
                s.check(defaults[s.name])


def _out_of_bounds(s: Setting):
    """Values the declaration refuses: below its minimum, above its maximum, not among its choices."""
    if s.choices:
        yield "no-such-choice"
        return
    if s.kind is bool:
        yield "yes"
        return
    if s.minimum is not None:
        yield s.kind(s.minimum - 1) if s.kind is int else s.minimum - max(1.0, abs(s.minimum))
    if s.maximum is not None:
        yield s.kind(s.maximum + 1) if s.kind is int else s.maximum + max(1.0, abs(s.maximum))


@pytest.mark.parametrize("name", solver_names())
def test_every_refused_value_of_every_solver_is_one_line_naming_its_setting(name):
    solver, case = get_solver(name), load_case("case1")
    try:
        solver.check_case(case)
    except InputError:
        case = load_case("spheric10")
    refused = 0
    for s in solver.settings:
        for bad in _out_of_bounds(s):
            with pytest.raises(InputError) as err:
                solver.resolve_settings(case, {s.name: bad})
            text = str(err.value)
            assert "\n" not in text and (f"--set {s.name}" in text or "--resolution" in text), text
            assert "allowed:" in text, text
            refused += 1
    assert refused >= 3


@pytest.mark.parametrize("name", ["mps", "levelset", "linear", "mps-enhanced"])
def test_a_bad_set_on_the_command_line_exits_2_and_writes_nothing(name, tmp_path):
    bad = next(f"{s.name}={v}" if not isinstance(v, str) else f'{s.name}="{v}"'
               for s in get_solver(name).settings if s.name != "resolution" for v in _out_of_bounds(s))
    proc = subprocess.run([sys.executable, "-m", "workbench", "run", "case1", "--solver", name, "--set", bad,
                           "--runs", str(tmp_path / "runs")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and f"--set {bad.split('=')[0]}" in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_the_settings_command_lists_every_setting_with_type_default_bounds_and_help():
    proc = subprocess.run([sys.executable, "-m", "workbench", "settings", "mps-enhanced"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    solver = get_solver("mps-enhanced")
    assert out.startswith(f"mps-enhanced: {len(solver.settings)} settings")
    for s in solver.settings:
        assert f"{s.name}: " in out, s.name
    assert "re_laplacian: number in l0, default 2.1; allowed: a number > 0" in out
    assert "shifting_max_diffusion: number, default 0.2; allowed: 0 <= value <= 0.5" in out
    assert "stabiliser: text, default \"shifting\"; allowed: none | shifting" in out
    resolved = settings_listing("levelset", load_case("case1"), "quick")
    assert "resolution: number in m, default 0.02;" in resolved


def test_the_docs_settings_tables_are_what_the_code_declares():
    found = {}
    for doc in sorted((ROOT / "docs").glob("*.md")):
        found.update(docs_tables(doc.read_text(encoding="utf-8")))
    assert {"mps mps-traditional mps-enhanced", "levelset", "openfoam"} <= set(found)
    for names, table in found.items():
        assert table == generated_table(names), f"{names}: run workbench settings --write-docs on its doc"


def test_adding_a_setting_is_one_entry_in_the_table(tmp_path):
    """A new setting declared once is a default, a typed and bounded --set, and a listing line."""
    from workbench.solvers.mps.solver import MPSEnhancedSolver

    class WithOneMore(MPSEnhancedSolver):
        settings = MPSEnhancedSolver.settings.plus(integer("smoothing_passes", 2, "passes of a smoother", minimum=0))

    solver, case = WithOneMore(), load_case("case1")
    assert solver.default_settings(case)["smoothing_passes"] == 2
    assert solver.resolve_settings(case, {"smoothing_passes": 5})["smoothing_passes"] == 5
    with pytest.raises(InputError, match=r"--set smoothing_passes: must be >= 0, got -1"):
        solver.resolve_settings(case, {"smoothing_passes": -1})
    with pytest.raises(InputError, match="must be an integer"):
        solver.resolve_settings(case, {"smoothing_passes": 0.5})
    assert "smoothing_passes" in solver.settings.markdown()
