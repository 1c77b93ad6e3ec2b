"""Property-based fuzzing of every input a user writes: case files, experiment source folders, --set values.

Hypothesis mutates the built-in case files (workbench/cases/*.toml), the README's documented schema
(a table motion, water boxes), the SPHERIC source folder and a small made-up source: keys removed
and added, values replaced by wrong types, NaN/inf, zero, negative, huge and tiny numbers, lists
emptied and duplicated, CSV tables with too few rows, unsorted or non-numeric times, garbage
headers, and paths that lead out of the folder (absolute, '..', a symbolic link). Every example
must either load or be refused with one InputError line naming the file (and, except for a file
that is not TOML at all, the key), with no other exception, within a second and without a large
allocation (tracemalloc peak). Solver settings: every solver's resolve_settings with generated
overrides.

Example counts: the ``default`` Hypothesis profile (tests/conftest.py) keeps the whole module
within about a minute; ``pytest tests/test_input_fuzz.py --hypothesis-profile=thorough`` runs many
more. Each crash the fuzzer found is kept as an ``@example``.
"""

from __future__ import annotations

import copy
import datetime
import math
import re
import shutil
import time
import tomllib
import tracemalloc
from pathlib import Path

import pytest
import tomli_w
from hypothesis import event, example, given, strategies as st

from workbench.errors import InputError
from workbench.model.case import BUILTIN_DIR, Case, load_case

#: the most a single load may allocate (tracemalloc peak; numpy reports its buffers to it)
MAX_PEAK_BYTES = 64 << 20
#: the most CPU time one load may take (s)
MAX_SECONDS = 1.0
SECRET = "SECRET:do-not-echo"  # not a name: a name may be named back, file text may not
SPHERIC = BUILTIN_DIR / "data" / "spheric_test10"


# the TOML the fuzzers write: tomli-w (tomllib only reads); the writer of the mutated documents
# --------------------------------------------------------------------------------------------


def toml_document(doc: dict) -> str:
    return tomli_w.dumps(doc)


def test_the_toml_writer_round_trips_the_builtin_files():
    for f in sorted(BUILTIN_DIR.glob("*.toml")) + [SPHERIC / "source.toml"]:
        doc = tomllib.loads(f.read_text())
        assert tomllib.loads(toml_document(doc)) == doc, f


# --------------------------------------------------------------------------------------------
# mutations
# --------------------------------------------------------------------------------------------

NASTY_NUMBERS = [0, -1, 0.0, -0.0, 1, 2, -1e-9, 1e-300, 5e-324, 1e300, 1.7976931348623157e308, -1e300,
                 10**30, 2**63, -(2**63), 10**400, math.nan, math.inf, -math.inf, 0.5, 1e-3, 1e9]
NASTY_TEXT = ["", " ", "TODO: fill in", "../outside/secret.csv", "/etc/passwd", "link_out.csv", "a\nb", "x" * 300,
              "nope.csv", ".", "..", "data", "data/spheric_test10", "table.csv", "fuzz.csv", "sensor1", "P1", "t",
              "\x00", "~", "data/../../outside", "C:\\x", "s", "Pa", "ms", "envelope", "series", "roll", "table",
              "none", "sway", "digitised", "measured"]
PLAIN_TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
SCALARS = st.one_of(
    st.sampled_from(NASTY_NUMBERS), st.floats(allow_nan=True, allow_infinity=True), st.integers(),
    st.sampled_from(NASTY_TEXT), PLAIN_TEXT, st.booleans(),
    st.sampled_from([datetime.datetime(1979, 5, 27, 7, 32), datetime.date(2024, 1, 1), datetime.time(7, 0)]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(PLAIN_TEXT, inner, max_size=3)),
                      max_leaves=6)
UNKNOWN_KEYS = st.one_of(st.sampled_from(["colour", "lenght", "Length", "", " ", "a.b", "note2", "x\ny"]), PLAIN_TEXT)


def _places(doc) -> list[tuple]:
    """Every (container, key) of the document, tables and arrays alike."""
    out = []

    def walk(node):
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in list(items):
            out.append((node, k))
            if isinstance(v, (dict, list)):
                walk(v)

    walk(doc)
    return out


def mutate(draw, doc: dict, n_max: int = 3) -> dict:
    """Apply 0..n_max random mutations to a deep copy of ``doc``.

    Where and how to mutate is chosen with a Random seeded by Hypothesis (uniform over the
    document: Hypothesis's own draws favour the first key and the first choice); the values put
    in are drawn from the strategies, so that their edge cases (NaN, huge integers, ...) come up
    often.
    """
    rnd = draw(st.randoms(use_true_random=True))
    doc = copy.deepcopy(doc)
    for _ in range(rnd.randint(0, n_max)):
        places = _places(doc)
        op = rnd.choice(["delete", "replace", "replace", "add", "duplicate", "empty", "scale", "nudge", "nudge"])
        if not places:
            op = "add"
        if op == "add":
            tables = [doc] + [c[k] for c, k in places if isinstance(c[k], dict)]
            rnd.choice(tables)[draw(UNKNOWN_KEYS)] = draw(VALUES)
            continue
        container, key = rnd.choice(places)
        value = container[key]
        if op == "delete":
            del container[key]
        elif op == "replace":
            container[key] = draw(VALUES)
        elif op == "duplicate" and isinstance(value, list) and value:
            value.append(copy.deepcopy(rnd.choice(value)))
        elif op == "empty" and isinstance(value, (list, dict)):
            value.clear()
        elif op == "nudge" and isinstance(value, (int, float)) and not isinstance(value, bool):
            container[key] = value * rnd.choice([0.5, 0.9, 1.1, 2.0])  # often still a valid case
        elif op == "scale" and isinstance(value, (int, float)) and not isinstance(value, bool):
            factor = rnd.choice([0, -1, 1e-12, 1e-6, 1e3, 1e9, 1e300, math.nan, math.inf])
            try:
                container[key] = value * factor
            except OverflowError:
                container[key] = math.inf
        else:
            container[key] = draw(VALUES)
    return doc


CELLS = ["0", "1", "-1", "0.5", "2", "1e308", "1e309", "-1e309", "nan", "inf", "", "x", "0x10", "1_0", " 2 ",
         "1e-320", "3.0", "10", "-0", SECRET]
HEADERS = ["t_s,x_m,y_m,theta_deg", "t_s,roll_deg", "t_s,x_m,y_m,theta_deg,extra", "t_s,t_s,x_m,y_m,theta_deg",
           "time,x,y,theta", "", f"root:x:0:0:{SECRET}:/root:/bin/bash", "t_s;x_m;y_m;theta_deg",
           "time_ms,P1,P2", "t,p_min,p_max", "probe,impact,t,p", "t_s,p_Pa"]


@st.composite
def csv_text(draw, header: str, n_columns: int) -> str:
    """A CSV near ``header``: increasing times by default, then cells, rows and header mutated."""
    rnd = draw(st.randoms(use_true_random=True))
    n_rows = rnd.choice([0, 1, 3, 4, 5, 8, 12, 12, 12])
    t = 0.0
    rows = []
    for _ in range(n_rows):
        t += rnd.choice([0.1, 0.25, 1.0, 1.0, 1.0, 0.0, -0.5, 1e-300])
        rows.append([repr(t)] + [repr(rnd.uniform(-0.05, 0.05)) for _ in range(n_columns - 1)])
    for _ in range(rnd.randint(0, 3)):
        if rows:
            row = rnd.choice(rows)
            kind = rnd.choice(["cell", "cell", "drop", "add", "reverse"])
            if kind == "cell" and row:
                row[rnd.randrange(len(row))] = draw(st.sampled_from(CELLS))
            elif kind == "drop" and row:
                row.pop()
            elif kind == "add":
                row.append(draw(st.sampled_from(CELLS)))
            else:
                rows.reverse()
    head = header if rnd.random() < 0.7 else rnd.choice(HEADERS)
    comment = rnd.choice(["", "# a comment\n", f"# {SECRET}\n", "#\n\n"])
    body = "\n".join(",".join(r) for r in rows)
    return comment + head + "\n" + body + rnd.choice(["\n", "", "\r\n", "\n\n# end\n"])


# --------------------------------------------------------------------------------------------
# the folders
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """root/outside (files a case must never read) and root/case (where case files are written)."""
    root = tmp_path_factory.mktemp("fuzz")
    outside = root / "outside"
    outside.mkdir()
    (outside / "secret.csv").write_text(f"# {SECRET}\nt_s,x_m,y_m,theta_deg\n0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0,0\n"
                                        "4,0,0,0\n5,0,0,0\n6,0,0,0\n7,0,0,0\n8,0,0,0\n9,0,0,0\n10,0,0,0\n11,0,0,0\n")
    (outside / "passwd").write_text(f"root:x:0:0:{SECRET}:/root:/bin/bash\n")
    shutil.copytree(SPHERIC, outside / "source")
    case_dir = root / "case"
    (case_dir / "data").mkdir(parents=True)
    shutil.copytree(SPHERIC, case_dir / "data" / "spheric_test10")
    (case_dir / "table.csv").write_text("t_s,x_m,y_m,theta_deg\n0,0,0,0\n1,0.01,0,1\n2,0,0,0\n3,-0.01,0,-1\n"
                                        "4,0,0,0\n5,0,0,0\n6,0,0,0\n7,0,0,0\n8,0,0,0\n9,0,0,0\n10,0,0,0\n11,0,0,0\n")
    (case_dir / "link_out.csv").symlink_to(outside / "secret.csv")
    (case_dir / "link_dir").symlink_to(outside)
    return root


def _schema_cases() -> dict[str, dict]:
    """The built-in cases and the README's documented variants (table motion, water boxes)."""
    docs = {f.stem: tomllib.loads(f.read_text()) for f in sorted(BUILTIN_DIR.glob("*.toml"))}
    table = copy.deepcopy(docs["case1"])
    table["name"] = "tabled"
    table["motion"] = {"type": "table", "table": "table.csv", "pivot": [0.6, 0.0], "note": "README schema"}
    docs["table"] = table
    boxes = copy.deepcopy(docs["case2"])
    boxes["name"] = "boxes"
    boxes["water"] = {"box": [{"x": [0.0, 0.3], "y": [0.0, 0.4]}, {"x": [0.5, 1.2], "y": [0.0, 0.05]}]}
    boxes["motion"] = {"type": "roll", "pivot": [0.6, 0.3], "amplitude": 4.0, "period": 1.5}
    docs["boxes"] = boxes
    return docs


CASES = _schema_cases()
WHOLE_FILE_PROBLEMS = ("not valid TOML", "not a UTF-8 text file", "too large for", "cannot be read")


def _resolves_outside(value, folder: Path) -> bool:
    if not isinstance(value, str) or not value.strip() or "\x00" in value:
        return False
    try:
        target = (folder / value).resolve()
    except (OSError, RuntimeError, ValueError):
        return False
    return not target.is_relative_to(folder.resolve())


def check_refusal(err: InputError, file: Path) -> None:
    msg = str(err)
    assert "\n" not in msg and "\r" not in msg, msg
    assert SECRET not in msg, msg
    assert err.source == str(file), (err.source, msg)
    assert err.key or any(p in err.problem for p in WHOLE_FILE_PROBLEMS), msg


def outcome(out) -> str:
    """How an example ended, for ``--hypothesis-show-statistics``: loaded, or the key refused."""
    if not isinstance(out, InputError):
        return "loaded"
    key = re.sub(r"\[[0-9]+\]", "[i]", out.key or "(whole file)")
    return f"refused: {key}"


def _status_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise KeyError(field)


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process (Linux /proc/self/clear_refs); False if impossible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def measured(fn):
    """fn() -> (result or InputError, CPU seconds, peak bytes allocated). Other exceptions propagate.

    CPU time, not wall time: the limit is on the work a load does, whatever else the 2 cores run.

    The peak is the rise of the process's peak RSS (reset before the call): cheap, and it sees
    every allocation, Python's and numpy's. Where the kernel mark cannot be reset, tracemalloc."""
    use_rss = _reset_peak_rss()
    if use_rss:
        base = _status_kib("VmRSS")
    else:
        tracemalloc.start()
    t0 = time.process_time()
    try:
        try:
            out = fn()
        except InputError as err:
            out = err
        seconds = time.process_time() - t0
        peak = (_status_kib("VmHWM") - base) * 1024 if use_rss else tracemalloc.get_traced_memory()[1]
        return out, seconds, peak
    finally:
        if not use_rss:
            tracemalloc.stop()


def test_the_allocation_measure_sees_a_large_array():
    import numpy as np

    _, _, small = measured(lambda: None)
    _, _, large = measured(lambda: np.ones(16 << 20).sum())  # 128 MiB
    assert small < MAX_PEAK_BYTES <= 128 << 20 <= large + (8 << 20)


# --------------------------------------------------------------------------------------------
# case files
# --------------------------------------------------------------------------------------------


@st.composite
def case_files(draw):
    """(TOML text, motion table CSV text or None): a mutated case, sometimes with a fuzzed table."""
    rnd = draw(st.randoms(use_true_random=True))
    doc = mutate(draw, CASES[rnd.choice(sorted(CASES))])
    table = None
    if rnd.random() < 0.35 and isinstance(doc.get("motion"), dict):
        motion = doc["motion"]
        kind = rnd.choice(["table", "roll"])
        motion.clear()
        motion.update({"type": kind, "table": "fuzz.csv" if rnd.random() < 0.7 else rnd.choice(
            NASTY_TEXT[:8] + ["link_dir/secret.csv", "data/../fuzz.csv", "../case/fuzz.csv"])})
        if kind == "roll" or rnd.random() < 0.5:
            motion["pivot"] = rnd.choice([[0.45, 0.0], [0.0, 0.0], [0.3, 0.1], [1e9, 0.0], [math.nan, 0.0]])
        if rnd.random() < 0.3:
            motion["knot_spacing"] = rnd.choice([0.25, 1.0, 1e-9, 1e-300, 100.0, 0.0, -1.0, math.nan])
        run = doc.get("run")
        if isinstance(run, dict) and rnd.random() < 0.8:
            run["end_time"] = rnd.choice([0.5, 1.0, 2.0, 10.0])
            run.pop("snapshot_times", None)
        header = "t_s,x_m,y_m,theta_deg" if kind == "table" else "t_s,roll_deg"
        table = draw(csv_text(header, 4 if kind == "table" else 2))
    return toml_document(doc), table


def _load_and_show(file: Path):
    from workbench.commands.show import describe_case

    case = load_case(file)
    describe_case(str(file))  # what a user runs next: builds the motion, counts samples
    return case


@pytest.fixture(scope="module")
def warm():
    """Import and JIT everything once, so that the timed loads measure the checks only."""
    from workbench.commands.show import describe_case

    describe_case("spheric10")
    describe_case("case1")


@given(case_files())
@example(("name = 'x'\n" + "a = [" * 3000, None))  # nested arrays: tomllib's RecursionError
@example((toml_document({**CASES["case1"], "tank": {"length": 10**400, "height": 0.6}}), None))  # float(int) overflow
@example((toml_document({**CASES["table"], "motion": {"type": "table", "table": "x" * 300}}), None))  # ENAMETOOLONG
@example((toml_document({**CASES["table"], "motion": {"type": "table", "table": "\x00"}}), None))  # embedded NUL
@example((toml_document({**CASES["spheric10"], "motion": {**CASES["spheric10"]["motion"], "knot_spacing": 1e-9}}),
          None))  # a 64 GB knot array
@example((toml_document({**CASES["table"], "motion": {"type": "table", "table": "fuzz.csv", "knot_spacing": 0.25}}),
          "t_s,x_m,y_m,theta_deg\n0,0,0,0\n0.1,0,0,0\n0.2,0,0,0\n0.3,0,0,0\n5,0,0,0\n10,0,0,0\n11,0,0,0\n"))  # no spline
@example((toml_document({**CASES["table"], "motion": {"type": "table", "table": "fuzz.csv", "knot_spacing": 0.25}}),
          "t_s,x_m,y_m,theta_deg\n0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0,0\n"))  # 4 rows: ZeroDivisionError
@example((toml_document({**CASES["case1"], "probes": [{"name": "P1\n", "x": 0.0, "y": 0.02}]}), None))  # name + newline
@example((toml_document({**CASES["case1"], "run": {"end_time": 1e9, "probe_interval": 0.001}}), None))  # 7 TiB of times
@example((toml_document({**CASES["table"], "motion": {"type": "table", "table": "/etc/passwd"}}), None))  # echoed
@example((toml_document({**CASES["case1"], "fluid": {**CASES["case1"]["fluid"], "x\ny": 1}}), None))  # 2-line message
@example((toml_document({**CASES["case1"], "": 1}), None))  # an unknown key the message did not name
@example((toml_document({**CASES["table"], "motion": {"type": "table", "table": "link_dir/secret.csv"}}), None))
def test_every_case_file_loads_or_is_refused_in_one_line(world, warm, case_file):
    text, table = case_file
    folder = world / "case"
    file = folder / "fuzz.toml"
    file.write_text(text, encoding="utf-8")
    (folder / "fuzz.csv").unlink(missing_ok=True)
    if table is not None:
        (folder / "fuzz.csv").write_text(table, encoding="utf-8")
    out, seconds, peak = measured(lambda: _load_and_show(file))
    event(outcome(out))
    if isinstance(out, InputError):
        check_refusal(out, file)
    else:
        assert isinstance(out, Case)
        doc = tomllib.loads(text)
        assert_case_says_what_the_file_said(out, doc)
        for path in (doc["motion"].get("table"), (doc.get("experiment") or {}).get("source")):
            assert not _resolves_outside(path, folder), f"read {path!r} outside the case folder"
    assert seconds < MAX_SECONDS, f"{seconds:.2f} s: {str(out)[:200]}"
    assert peak < MAX_PEAK_BYTES, f"{peak / 2**20:.0f} MiB: {str(out)[:200]}"


def _same(got, written) -> bool:
    """A loaded value equals the written one (an integer written for a float counts as that float)."""
    if isinstance(written, bool) or isinstance(got, bool):
        return got == written
    if isinstance(written, (int, float)) and isinstance(got, (int, float)):
        return float(got) == float(written)
    return got == written


def assert_case_says_what_the_file_said(case: Case, doc: dict) -> None:
    """Every value the generated file gave for these keys is the loaded case's: a loader that silently
    ignored or altered an override would pass the type check but fails here."""
    scalar = [(("name",), case.name), (("gravity",), case.gravity), (("tank", "length"), case.tank.length),
              (("tank", "height"), case.tank.height), (("fluid", "density"), case.fluid.density),
              (("fluid", "kinematic_viscosity"), case.fluid.kinematic_viscosity),
              (("water", "depth"), case.water.depth), (("motion", "type"), case.motion.type),
              (("motion", "period"), case.motion.period), (("run", "end_time"), case.run.end_time),
              (("run", "probe_interval"), case.run.probe_interval)]
    for keys, got in scalar:
        node = doc
        for k in keys:
            node = node.get(k) if isinstance(node, dict) else None
        if node is not None:
            assert _same(got, node), f"{'.'.join(keys)}: the file said {node!r}, the case holds {got!r}"
    amplitude = (doc.get("motion") or {}).get("amplitude")
    if amplitude is not None and case.motion.type in ("sway", "roll"):
        assert _same(case.motion.amplitude, amplitude), f"motion.amplitude: {amplitude!r} became {case.motion.amplitude!r}"
    written = doc.get("probes") or []
    assert [p.name for p in case.probes] == [w["name"] for w in written]
    for p, w in zip(case.probes, written):
        assert _same(p.x, w["x"]) and _same(p.y, w["y"]), f"probe {p.name}: {w} became ({p.x}, {p.y})"


@given(st.one_of(
    st.binary(max_size=200),
    st.sampled_from([b"[" * 20000, b"a = [" * 3000, b"a = {b = " * 3000, f"root:x:0:0:{SECRET}".encode(),
                     b"\xff\xfe\x00n\x00a", b"name = 'a'\nname = 'b'\n", b"x" * (2 << 20)]),
    st.builds(lambda text, cut: text[:cut].encode(), st.sampled_from([toml_document(d) for d in CASES.values()]),
              st.integers(0, 3000))))
@example(b"a = [" * 3000)  # tomllib's RecursionError
@example(b"x" * (2 << 20))  # 2 MiB read whole
def test_a_file_that_is_not_a_case_is_refused_in_one_line(world, warm, content):
    file = world / "case" / "raw.toml"
    file.write_bytes(content)
    out, seconds, peak = measured(lambda: load_case(file))
    event(outcome(out))
    if isinstance(out, InputError):
        check_refusal(out, file)
    assert seconds < MAX_SECONDS and peak < MAX_PEAK_BYTES, (seconds, peak)


# --------------------------------------------------------------------------------------------
# experiment source folders
# --------------------------------------------------------------------------------------------

MADE_UP = {
    "title": "made-up source", "citation": "A. Author (2024)", "figure": "Fig. 1", "obtained": "digitised",
    "how": "by the test", "time_origin": "t = 0 at the start", "licence": "test data", "uncertainty": "+-1 px",
    "units": {"t": "ms", "p": "kPa"},
    "curve": [{"file": "two.csv", "kind": "series", "probes": ["P1", "P2"], "columns": {"t": "time_ms"},
               "time_offset": 0.5},
              {"name": "band", "file": "band.csv", "kind": "envelope", "probe": "P1", "units": {"t": "s", "p": "Pa"}}],
    "peaks": {"file": "peaks.csv", "curve": "band", "how": "detected", "n_max": 2},
    "file": [{"name": "two.csv", "what": "two probes", "rows": 5}],
}
MADE_UP_CSV = {
    "two.csv": "# a comment\ntime_ms,P1,P2\n0,1.0,2.0\n10,1.5,2.5\n20,2.0,3.0\n30,1.0,2.0\n",
    "band.csv": "t,p_min,p_max\n0.0,-5,5\n0.1,-4,60\n0.2,-3,7\n0.3,-3,7\n0.4,-3,80\n0.5,-3,7\n",
    "peaks.csv": "probe,impact,t,p,t_start,t_end,rise,curve\nP1,1,0.1,60,0.1,0.1,55,band\nP1,2,0.4,80,0.4,0.4,77,band\n",
}
SOURCES = {"made_up": MADE_UP, "spheric": tomllib.loads((SPHERIC / "source.toml").read_text())}


@st.composite
def source_folders(draw):
    """(which base folder, source.toml text, {csv name: text or bytes}): a mutated source and maybe fuzzed CSVs."""
    rnd = draw(st.randoms(use_true_random=True))
    base = rnd.choice(sorted(SOURCES))
    doc = mutate(draw, SOURCES[base])
    csvs = {}
    if base == "made_up":
        for name, text in MADE_UP_CSV.items():
            if rnd.random() < 0.25:
                header = text.split("\n")[1 if text.startswith("#") else 0]
                csvs[name] = draw(csv_text(header, header.count(",") + 1))
            elif rnd.random() < 0.03:
                csvs[name] = draw(st.binary(max_size=64))  # not a text file at all
        if rnd.random() < 0.3:  # point a file entry somewhere else
            entry = rnd.choice(["curve", "file", "peaks"])
            target = rnd.choice(["../outside/secret.csv", "/etc/passwd", "link_out.csv", "link_dir/passwd",
                                 "two.csv", "band.csv", "sub/../two.csv", "nothere.csv", "."])
            if entry == "peaks" and isinstance(doc.get("peaks"), dict):
                doc["peaks"]["file"] = target
            elif isinstance(doc.get(entry), list) and doc[entry] and isinstance(doc[entry][0], dict):
                doc[entry][0]["file" if entry == "curve" else "name"] = target
    return base, toml_document(doc), csvs


@pytest.fixture(scope="module")
def source_world(world):
    """Fresh copies of the two base folders, with links out of them."""
    out = {}
    for base in SOURCES:
        d = world / "sources" / base
        d.mkdir(parents=True)
        if base == "spheric":
            shutil.copytree(SPHERIC, d, dirs_exist_ok=True)  # with its repeatability/ register
        (d / "link_out.csv").symlink_to(world / "outside" / "secret.csv")
        (d / "link_dir").symlink_to(world / "outside")
        out[base] = d
    return out


def _load_and_check(folder: Path):
    from workbench.experiment.source import compare_stored_peaks, load_experiment

    src = load_experiment(folder)
    src.summary_lines()  # what `workbench show` and `experiment check` print
    if src.peaks is not None:
        compare_stored_peaks(src)  # what `workbench experiment check` does next
    return src


@given(source_folders())
@example(("made_up", toml_document({**MADE_UP, "peaks": {**MADE_UP["peaks"], "file": "/etc/passwd"}}), {}))
@example(("made_up", toml_document(MADE_UP), {"peaks.csv": f"probe,impact,t,p\n{SECRET},1,0.1,60\n"}))  # echoed
@example(("made_up", toml_document({**MADE_UP, "file": [{"name": "band.csv", "what": "x", "rows": 1}]}),
          {"band.csv": b"\xff\xfe binary"}))  # read_text of a binary file in the row count
@example(("made_up", toml_document({**MADE_UP, "curve": [{**MADE_UP["curve"][1], "name": "a:b"}]}), {}))
@example(("made_up", toml_document({**MADE_UP, "peaks": {**MADE_UP["peaks"], "file": "link_dir/passwd"}}), {}))
def test_every_source_folder_loads_or_is_refused_in_one_line(source_world, warm, source):
    from workbench.experiment.source import ExperimentSource

    base, text, csvs = source
    folder = source_world[base]
    (folder / "source.toml").write_text(text, encoding="utf-8")
    if base == "made_up":
        for name, content in MADE_UP_CSV.items():
            content = csvs.get(name, content)
            if isinstance(content, bytes):
                (folder / name).write_bytes(content)
            else:
                (folder / name).write_text(content, encoding="utf-8")
    out, seconds, peak = measured(lambda: _load_and_check(folder))
    event(f"{base} {outcome(out)}")
    if isinstance(out, InputError):
        msg = str(out)
        assert "\n" not in msg and SECRET not in msg, msg
        assert out.source is not None and Path(out.source).resolve().is_relative_to(folder.resolve()), msg
        assert out.key or any(p in out.problem for p in WHOLE_FILE_PROBLEMS), msg
    else:
        assert isinstance(out, ExperimentSource)
        assert all(c.file.resolve().is_relative_to(folder.resolve()) for c in out.curves)
    assert seconds < MAX_SECONDS, f"{seconds:.2f} s: {str(out)[:200]}"
    assert peak < MAX_PEAK_BYTES, f"{peak / 2**20:.0f} MiB: {str(out)[:200]}"


# --------------------------------------------------------------------------------------------
# --set values of every solver
# --------------------------------------------------------------------------------------------


def _solvers():
    from workbench.solvers.registry import solver_table

    return sorted(solver_table())


SETTING_VALUES = st.one_of(
    st.sampled_from(NASTY_NUMBERS), st.floats(allow_nan=True, allow_infinity=True), st.integers(),
    st.integers(-3, 40), st.floats(0, 2), st.sampled_from(NASTY_TEXT), PLAIN_TEXT, st.booleans(),
    st.sampled_from([None, [], {}, [1, 2], {"a": 1}, datetime.date(2024, 1, 1), "nonsingular", "koshizuka",
                     "conservative", "difference", "min", "self", "rs", "sa", "global", "none", "lab", "tank",
                     "auto", "upwind", "linearUpwind", "sloshing2D", "/tmp", "../templates"]))


@pytest.fixture(scope="module")
def setting_cases():
    box = copy.deepcopy(CASES["boxes"])
    from workbench.model.case import case_from_dict

    return {"case1": load_case("case1"), "spheric10": load_case("spheric10"), "boxes": case_from_dict(box, None)}


@given(st.sampled_from(_solvers()), st.sampled_from(["case1", "spheric10", "boxes"]), st.data())
@example("levelset", "case1", {"resolution": 0.0002})  # 18 million cells, ETA 50 hours
@example("openfoam", "case1", {"resolution": 1e-320})  # round(inf): OverflowError
@example("linear", "case1", {"n_modes": 10**12})  # np.arange(10^12) at run time
@example("mps", "case1", {"dummy_layers": 10**9})  # a billion dummy particles
@example("mps", "case1", {"courant": math.inf, "dt_max": math.inf})  # an infinite time step
@example("linear", "case1", {"x\ny": 1})  # a two-line message
@example("openfoam", "case1", {"max_delta_t": None})  # None passed through to the checks: TypeError
@example("levelset", "boxes", {"cfl": None})
def test_every_set_value_is_taken_or_refused_in_one_line(setting_cases, solver_name, case_name, data):
    from workbench.solvers.registry import get_solver

    solver = get_solver(solver_name)
    case = setting_cases[case_name]
    if isinstance(data, dict):
        overrides, profile = data, "default"
    else:
        keys = sorted(solver.default_settings(case))
        overrides = data.draw(st.dictionaries(st.one_of(st.sampled_from(keys), UNKNOWN_KEYS), SETTING_VALUES,
                                              max_size=4))
        profile = data.draw(st.sampled_from(["default", "default", "quick", "fast", ""]))
    out, seconds, peak = measured(lambda: solver.resolve_settings(case, overrides, profile))
    event(f"{solver_name} {outcome(out)}")
    if isinstance(out, InputError):
        msg = str(out)
        assert "\n" not in msg, msg
        assert out.key and out.key.startswith(("--set", "--resolution", "--profile")), msg
    else:
        assert isinstance(out, dict) and set(overrides) <= set(out)
        for key, value in overrides.items():  # every accepted override is the value the run gets
            assert _same(out[key], value), f"--set {key}={value!r} became {out[key]!r}"
    assert seconds < MAX_SECONDS and peak < MAX_PEAK_BYTES, (seconds, peak, str(out)[:200])
