"""Case files: the built-in cases, user cases, and every kind of bad input refused with one clear line."""

from __future__ import annotations

import math
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest

from workbench.model.case import builtin_case_names, load_case
from workbench.errors import InputError

BASE = """
name = "mine"
gravity = 9.81
[tank]
length = 0.8
height = 0.4
[fluid]
density = 1000.0
kinematic_viscosity = 1.0e-6
[water]
depth = 0.1
[motion]
type = "sway"
amplitude = 0.01
period = 1.5
[[probes]]
name = "L1"
x = 0.0
y = 0.05
[run]
end_time = 2.0
probe_interval = 0.001
"""


def write(tmp_path: Path, text: str, name: str = "mine.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_builtin_cases_are_the_papers_and_spherics():
    assert builtin_case_names() == ["case1", "case2", "spheric10"]
    c1, c2 = load_case("case1"), load_case("case2")
    for c, period in ((c1, 1.74), (c2, 1.94)):
        assert (c.tank.length, c.tank.height, c.water.depth) == (1.2, 0.6, 0.12)
        assert (c.fluid.density, c.fluid.kinematic_viscosity) == (998.2, 1.0e-6)
        assert (c.motion.type, c.motion.amplitude, c.motion.period) == ("sway", 0.06, period)
        assert c.run.end_time == 10.0 and c.run.probe_interval == 0.001
        assert [(p.name, p.x, p.y, p.wall) for p in c.probes] == [
            ("P1", 0.0, 0.02, "left"), ("P2", 0.0, 0.10, "left"), ("P3", 1.2, 0.02, "right"), ("P4", 1.2, 0.10, "right")]
        assert all(p.assumed and "not given in the paper" in p.note for p in c.probes)
        assert c.experiment.source is None and "No digitised curves" in c.experiment.note
    s = load_case("spheric10")
    assert (s.tank.length, s.tank.height, s.water.depth) == (0.9, 0.508, 0.093)
    assert (s.fluid.density, s.fluid.kinematic_viscosity) == (998.0, 8.96e-7)
    assert s.motion.type == "roll" and s.motion.pivot == (0.45, 0.0)
    assert s.run.end_time == pytest.approx(s.motion.end_of_table) == pytest.approx(8.35)
    assert [(p.name, p.x, p.y, p.assumed) for p in s.probes] == [("sensor1", 0.0, 0.093, False)]
    assert s.experiment.source is not None and (s.experiment.source / "README.md").is_file()


def test_user_case_with_boxes_roll_and_table(tmp_path):
    dam = BASE.replace("[water]\ndepth = 0.1", "[[water.box]]\nx = [0.0, 0.2]\ny = [0.0, 0.3]\n"
                       "[[water.box]]\nx = [0.5, 0.8]\ny = [0.0, 0.05]")
    dam = dam.replace('type = "sway"\namplitude = 0.01\nperiod = 1.5', 'type = "none"')
    c = load_case(write(tmp_path, dam))
    assert c.water.depth is None and c.water.area == pytest.approx(0.2 * 0.3 + 0.3 * 0.05)
    assert c.water.contains(0.1, 0.29) and not c.water.contains(0.3, 0.01)
    assert c.water.signed_distance(0.1, 0.2) == pytest.approx(0.1)  # 0.1 m from the box top and sides

    roll = BASE.replace('type = "sway"\namplitude = 0.01', 'type = "roll"\npivot = [0.4, 0.0]\namplitude = 3.0')
    assert load_case(write(tmp_path, roll)).motion.pivot == (0.4, 0.0)

    (tmp_path / "m.csv").write_text("# my table\nt_s,x_m,y_m,theta_deg\n0,0,0,0\n1,0.01,0,1\n2,0,0,0\n3,-0.01,0,-1\n")
    tab = BASE.replace('type = "sway"\namplitude = 0.01\nperiod = 1.5', 'type = "table"\ntable = "m.csv"')
    c = load_case(write(tmp_path, tab))
    assert c.motion.table_data.shape == (4, 4)
    assert c.motion.table_data[1, 3] == pytest.approx(np.radians(1.0))


def test_fingerprint_follows_physics_not_prose(tmp_path):
    a = load_case(write(tmp_path, BASE, "a.toml"))
    b = load_case(write(tmp_path, BASE.replace('name = "mine"', 'name = "mine"\ndescription = "other words"'), "b.toml"))
    c = load_case(write(tmp_path, BASE.replace("amplitude = 0.01", "amplitude = 0.02"), "c.toml"))
    assert a.content_hash() == b.content_hash() != c.content_hash()


BAD = [
    # (replace, with, key named in the message, text in the message)
    ("[tank]", "colour = 'red'\n[tank]", "colour", "unknown key"),
    ("length = 0.8\n", "", "tank.length", "missing"),
    ("height = 0.4", "height = 'tall'", "tank.height", "must be a number"),
    ("depth = 0.1", "depth = 0.5", "water.depth", "ceiling"),
    ("depth = 0.1", "depth = -0.1", "water.depth", "> 0"),
    ("x = 0.0\ny = 0.05", "x = 0.3\ny = 0.05", "probes[0].x", "not on a wall"),
    ("period = 1.5", "period = 0.0", "motion.period", "must be >= 0.001"),
    ("period = 1.5", "period = -1.5", "motion.period", "must be >= 0.001"),
    ('type = "sway"', 'type = "heave"', "motion.type", '"none" | "sway" | "roll" | "table"'),
    ("amplitude = 0.01\n", "", "motion.amplitude", "missing"),
    ('type = "sway"\namplitude = 0.01\nperiod = 1.5', 'type = "roll"\npivot = [0.4, 0.0]\ntable = "nope.csv"',
     "motion.table", "does not exist"),
    ("probe_interval = 0.001", "probe_interval = 5.0", "run.probe_interval", "longer than end_time"),
    ("probe_interval = 0.001", "probe_interval = 0.001\nsnapshot_times = [3.0]", "run.snapshot_times", "outside"),
    ("[fluid]", "[fluids]\n[fluid]", "fluids", "unknown key"),
]


@pytest.mark.parametrize("old,new,key,text", BAD)
def test_bad_case_is_refused_with_file_key_and_allowed(tmp_path, old, new, key, text):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(InputError) as info:
        load_case(path)
    msg = str(info.value)
    assert str(path) in msg and key in msg and text in msg, msg
    assert "\n" not in msg


def test_table_not_monotonic_and_beyond_end(tmp_path):
    (tmp_path / "r.csv").write_text("t_s,roll_deg\n0,0\n1,1\n0.5,2\n2,0\n3,0\n")
    roll = BASE.replace('type = "sway"\namplitude = 0.01\nperiod = 1.5', 'type = "roll"\npivot = [0.4, 0]\ntable = "r.csv"')
    with pytest.raises(InputError, match=r"motion\.table.*not increasing"):
        load_case(write(tmp_path, roll))
    (tmp_path / "r.csv").write_text("t_s,roll_deg\n0,0\n0.5,1\n1.0,2\n1.5,0\n")
    with pytest.raises(InputError, match=r"run\.end_time.*past the end of the motion table"):
        load_case(write(tmp_path, roll))
    (tmp_path / "r.csv").write_text("t_s,angle\n0,0\n0.5,1\n1.0,2\n2.5,0\n")
    with pytest.raises(InputError, match=r"motion\.table: .*r\.csv: column 'roll_deg': missing \(header: t_s,angle\)"):
        load_case(write(tmp_path, roll))


def test_unknown_case_name_lists_builtins():
    with pytest.raises(InputError, match="case1, case2, spheric10"):
        load_case("case9")


def test_end_time_override_is_checked():
    c = load_case("spheric10")
    assert c.with_end_time(1.0).run.end_time == 1.0
    assert c.with_end_time(2.25).run.snapshot_times == (2.2,)
    with pytest.raises(InputError, match="past the end of the motion table"):
        c.with_end_time(9.0)


# ---- limits: refused at load with the key, the count and the allowed range ----------------------


@pytest.mark.parametrize("old,new,key,fragments", [
    ("end_time = 2.0", "end_time = 1e9", "run.probe_interval",
     ["1,000,000,000,001 probe samples", "end_time / probe_interval <= 5,000,000", "probe_interval >= 200 s",
      "end_time <= 5000 s"]),
    ("probe_interval = 0.001", "probe_interval = 1e-12", "run.probe_interval",
     ["2,000,000,000,001 probe samples", "probe_interval >= 4e-07 s"]),
    ("probe_interval = 0.001", "probe_interval = 0.001\nsnapshot_times = [" + ", ".join(f"{i / 1000:g}" for i in range(1500)) + "]",
     "run.snapshot_times", ["1,500 snapshot times", "at most 1,000"]),
    ("[tank]", "[tank]", "run.probe_interval", None),  # placeholder replaced below: probes x samples
])
def test_counts_beyond_the_limits_are_refused_at_load(tmp_path, old, new, key, fragments):
    text = BASE.replace(old, new, 1)
    if fragments is None:  # 64 probes at 1 MHz for 0.5 s: 500,001 samples x 64 = 32 million values
        probes = "".join(f'[[probes]]\nname = "Q{i}"\nx = 0.0\ny = {0.001 * i:g}\n' for i in range(63))
        text = text.replace("end_time = 2.0\nprobe_interval = 0.001", "end_time = 0.5\nprobe_interval = 1e-6") + probes
        fragments = ["500,001 probe samples x 64 probes = 32,000,064 values", "at most 20,000,000 values",
                     "probe_interval >= 1.601e-06 s"]
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_case(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}: ") and "\n" not in msg, msg
    for f in fragments:
        assert f in msg, (f, msg)


def test_a_case_at_the_sample_limit_loads_and_show_counts_without_building_the_times(tmp_path):
    import tracemalloc

    from workbench.commands.show import describe_case

    path = write(tmp_path, BASE.replace("end_time = 2.0", "end_time = 5000.0"))  # exactly 5,000,001 samples
    assert load_case(path).run.sample_count == 5_000_001
    describe_case(str(path))  # imports and compiles once
    tracemalloc.start()
    out = describe_case(str(path))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert "(5,000,001 samples)" in out
    assert peak < 8 << 20  # the 40 MB array of sample times is never built
    with pytest.raises(InputError, match=r"run\.end_time \(--end-time\): end_time 5000\.01 s"):
        load_case(path).with_end_time(5000.01)


@pytest.mark.parametrize("value", [math.nan, math.inf, -1.0, 0.0, 1e300])
def test_end_time_override_refuses_non_physical_values(value):
    with pytest.raises(InputError, match=r"run\.end_time \(--end-time\)"):
        load_case("case1").with_end_time(value)


@pytest.mark.parametrize("old,new,key", [
    ("length = 0.8", "length = 1e300", "tank.length"),
    ("length = 0.8", "length = 100000000000000000000000000000000000000000000000000000000000000000000000000000000000"
                     "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
                     "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
                     "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
     "tank.length"),
    ("gravity = 9.81", "gravity = nan", "gravity"),
    ("density = 1000.0", "density = inf", "fluid.density"),
    ("amplitude = 0.01", "amplitude = 1e6", "motion.amplitude"),
    ('name = "mine"', 'name = "mine\\n"', "name"),
    ('name = "L1"', 'name = "' + "L" * 65 + '"', "probes[0].name"),
])
def test_implausible_values_are_refused(tmp_path, old, new, key):
    text = BASE.replace(old, new, 1)
    assert text != BASE
    with pytest.raises(InputError) as info:
        load_case(write(tmp_path, text))
    assert f": {key}: " in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_knot_spacing_must_fit_the_table(tmp_path):
    rows = "".join(f"{t:g},0,0,{np.sin(t):.6f}\n" for t in np.arange(0.0, 3.01, 0.25))
    (tmp_path / "m.csv").write_text("t_s,x_m,y_m,theta_deg\n" + rows)
    tab = BASE.replace('type = "sway"\namplitude = 0.01\nperiod = 1.5', 'type = "table"\ntable = "m.csv"\nknot_spacing = KNOTS')
    tab = tab.replace("end_time = 2.0", "end_time = 3.0")
    assert load_case(write(tmp_path, tab.replace("KNOTS", "1.0"))).motion.knot_spacing == 1.0
    with pytest.raises(InputError, match=r"motion\.knot_spacing: 1e-09 s puts about 3e\+09 knots .*"
                                         r"\(allowed: knot_spacing >= 0\.3 s\)"):
        load_case(write(tmp_path, tab.replace("KNOTS", "1e-9")))
    assert load_case(write(tmp_path, tab.replace("KNOTS", "0.3"))).motion.knot_spacing == 0.3  # the bound holds
    # rows bunched at the start: knots every 0.5 s leave intervals without rows (no spline fits)
    bunched = "".join(f"{t:g},0,0,0\n" for t in list(np.arange(0.0, 0.26, 0.025)) + [2.5, 3.0])
    (tmp_path / "m.csv").write_text("t_s,x_m,y_m,theta_deg\n" + bunched)
    with pytest.raises(InputError, match=r"motion\.knot_spacing: the knot interval 0\.5 \.\. 1 s holds no row"):
        load_case(write(tmp_path, tab.replace("KNOTS", "0.5")))


# ---- paths: tables and experiment folders stay inside the case file's folder ---------------------


TABLE = "t_s,x_m,y_m,theta_deg\n0,0,0,0\n1,0.01,0,1\n2,0,0,0\n3,-0.01,0,-1\n"


def _table_case(tmp_path: Path, table: str) -> Path:
    d = tmp_path / "cases"
    d.mkdir(exist_ok=True)
    return write(d, BASE.replace('type = "sway"\namplitude = 0.01\nperiod = 1.5', f'type = "table"\ntable = "{table}"'))


@pytest.mark.parametrize("where", ["/etc/passwd", "../outside.csv", "link.csv", "linked_dir/outside.csv",
                                   "sub/../../outside.csv"])
def test_a_table_outside_the_case_folder_is_refused_without_reading_it(tmp_path, where):
    (tmp_path / "outside.csv").write_text("# root:x:0:0:root\n" + TABLE)
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "link.csv").symlink_to(tmp_path / "outside.csv")
    (tmp_path / "cases" / "linked_dir").symlink_to(tmp_path)
    path = _table_case(tmp_path, where)
    with pytest.raises(InputError) as info:
        load_case(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: motion.table: {where!r} leads outside {tmp_path / 'cases'} (not read)"), msg
    assert "--data-dir" in msg and "root:" not in msg


def test_a_data_dir_named_explicitly_lets_the_table_in(tmp_path, monkeypatch):
    from workbench.model.paths import set_data_dirs

    monkeypatch.setenv("WORKBENCH_DATA_DIRS", "")  # restored after the test: set_data_dirs extends it
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "m.csv").write_text(TABLE)
    path = _table_case(tmp_path, "../shared/m.csv")
    with pytest.raises(InputError, match="leads outside"):
        load_case(path)
    try:
        set_data_dirs([tmp_path / "shared"])
        assert load_case(path).motion.table == (tmp_path / "shared" / "m.csv").resolve()
        assert os.environ["WORKBENCH_DATA_DIRS"] == str((tmp_path / "shared").resolve())  # for child processes
    finally:
        set_data_dirs([])
        monkeypatch.setenv("WORKBENCH_DATA_DIRS", "")
    with pytest.raises(InputError, match="leads outside"):
        load_case(path)
    monkeypatch.setenv("WORKBENCH_DATA_DIRS", f"/nonexistent:{tmp_path / 'shared'}")
    assert load_case(path).motion.table_data.shape == (4, 4)
    with pytest.raises(InputError, match=r"--data-dir: folder '/nonexistent' does not exist"):
        set_data_dirs(["/nonexistent"])


def test_a_table_that_is_not_a_table_is_refused_without_echoing_it(tmp_path):
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "notes.csv").write_text("user:x:0:0:my-secret:/home:/bin/bash\nsecret,words\n")
    with pytest.raises(InputError) as info:
        load_case(_table_case(tmp_path, "notes.csv"))
    msg = str(info.value)
    assert "column 't_s': missing (the header line is not shown: not column names)" in msg and "secret" not in msg
    (tmp_path / "cases" / "notes.csv").write_text("t_s,x_m,y_m,theta_deg\n0,0,0,0\n1,0,0,my-password\n2,0,0,0\n3,0,0,0\n")
    with pytest.raises(InputError) as info:
        load_case(_table_case(tmp_path, "notes.csv"))
    msg = str(info.value)
    assert "notes.csv: line 3: not numeric (column 'theta_deg')" in msg and "password" not in msg, msg


def test_the_experiment_folder_stays_inside_the_case_folder(tmp_path):
    (tmp_path / "elsewhere").mkdir()
    text = BASE + '[experiment]\nsource = "../elsewhere"\n'
    d = tmp_path / "cases"
    d.mkdir()
    with pytest.raises(InputError, match=r"experiment\.source: '\.\./elsewhere' leads outside"):
        load_case(write(d, text))
