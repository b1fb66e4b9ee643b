"""Property-based: malformed CSV paths, TOML scenarios, sweep specs and URDF fragments,
made by mutating the shipped files (wrong types, non-finite and huge numbers, ragged
lists, missing and unknown keys, bad encodings, truncation), fed to the real command line
(``timescale.app.cli.main`` in this process).  Each run exits 2 or 3 with exactly one
stderr line ``error: ...; hint: ...`` (no traceback, never exit 1, "internal error"), or
is valid, within :data:`TIME_BOUND` seconds.

What is fuzzed is everything up to the expensive stage of each command, which is
replaced by a stub raising :class:`Reached` (a ``BaseException``, so that the command
line's own handler does not catch it): the projection of ``project`` (after the path's
real ``check_fits`` against the robot), the planner of ``simulate`` (after the scenario,
robot, plant and path are loaded and the limits built), the roll-out of a hand-made
profile's run (after its ``LoopConfig`` is built), and the sweep's cluster (after the
spec and its base scenario are loaded).  Every input check runs before that stage, so
reaching it means the input passed all of them; the stages themselves are tested
elsewhere.  :func:`test_hang_prone_inputs_in_a_subprocess` runs the inputs that once
hung or exhausted memory without stubs, in a child process under a memory limit and a
timeout.

The examples are derandomized (the same every run, so CI is stable); set
``TIMESCALE_FUZZ_EXAMPLES=N`` to run N random examples per test instead.  Inputs found
failing are frozen below as ``@example`` cases.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from timescale import bounds
from timescale.app.cli import main
from timescale.data import models_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: seconds one example may take: every input here is refused (or reaches the stub)
#: after reading at most INPUT_FILE_MAX_BYTES and checking sizes, in milliseconds on a
#: quiet machine; 10 s leaves room for a loaded CI runner
TIME_BOUND = 10.0

MODELS = models_dir()
_N = os.environ.get("TIMESCALE_FUZZ_EXAMPLES")


def fuzz_settings(examples: int):
    return settings(max_examples=int(_N) if _N else examples, deadline=None,
                    derandomize=not _N, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow,
                                           HealthCheck.data_too_large])


class Reached(BaseException):
    """The input passed every check and reached the stubbed expensive stage."""


class Hang(BaseException):
    """An example ran past twice the time bound (SIGALRM)."""


@contextmanager
def alarm(seconds: float):
    """Raise :class:`Hang` in this thread after ``seconds`` (Python code only)."""
    def ring(signum, frame):
        raise Hang(f"no answer after {seconds} s")
    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture
def stubs(monkeypatch):
    """Replace each command's expensive stage by :class:`Reached` (module doc)."""
    from timescale import projection
    from timescale.planning import planner
    from timescale.simulation import adaptive, run
    from timescale.sweeps import campaign

    def project(robot, path, **_):
        path.check_fits(robot)
        raise Reached("project")

    def reached(what):
        def stub(*args, **kwargs):
            raise Reached(what)
        return stub
    monkeypatch.setattr(projection, "project", project)
    monkeypatch.setattr(planner, "plan", reached("plan"))
    monkeypatch.setattr(run, "run_config", reached("run"))
    monkeypatch.setattr(adaptive, "run_adaptive", reached("run"))
    monkeypatch.setattr(campaign, "run_sweep", reached("sweep"))


def outcome(capfd, args: list[str]) -> str:
    """Run the command line on ``args``; assert the contract (module doc); return
    ``"refused"`` or ``"valid"``."""
    capfd.readouterr()
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:  # the CLI prints each on a line
        warnings.simplefilter("always")
        try:
            with alarm(2 * TIME_BOUND):
                status = main([str(a) for a in args])
        except Reached:
            status = 0
    elapsed = time.perf_counter() - start
    err = capfd.readouterr().err
    lines = [f"warning: {w.message}" for w in caught]
    lines += [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err and "internal error" not in err, err
    assert elapsed < TIME_BOUND, (elapsed, args)
    if status == 0:
        assert not any(ln.startswith("error") for ln in lines), lines
        event("valid")
        return "valid"
    assert status in (2, 3), (status, err)
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: ") and "; hint: " in lines[0], lines
    event(f"exit {status}: " + re.sub(r"'[^']*'|\S*/\S*|\b[-+]?\d[\d.e+-]*", "_",
                                     lines[0])[7:60])
    return "refused"


_FOLDER: list[Path] = []


@pytest.fixture(scope="module", autouse=True)
def _files_folder(tmp_path_factory):
    """One folder for the examples' files (pytest removes old ones)."""
    _FOLDER[:] = [tmp_path_factory.mktemp("fuzz")]


def temp_file(name: str, data: bytes) -> str:
    """``data`` in a new file named ``name`` (a folder of its own per example)."""
    file = Path(tempfile.mkdtemp(dir=_FOLDER[0])) / name
    file.write_bytes(data)
    return str(file)


# -- text-level mutations, shared -----------------------------------------------------------
def encoded(text: str, how: str) -> bytes:
    """``text`` as bytes: UTF-8 (with or without a byte-order mark), UTF-16, Latin-1 with
    an accented letter, with a NUL byte, or random binary."""
    if how == "utf-8-sig":
        return text.encode("utf-8-sig")
    if how == "utf-16":
        return text.encode("utf-16")
    if how == "latin-1":
        return ("# caf\xe9\n" + text).encode("latin-1", errors="replace")
    if how == "nul":
        return text.encode()[: len(text) // 2] + b"\0" + text.encode()[len(text) // 2:]
    return text.encode()


@st.composite
def as_bytes(draw, text: str) -> bytes:
    """``text`` encoded (in 1 of 8 examples otherwise than as UTF-8), then perhaps (1 in
    8) truncated at a random byte."""
    how = "utf-8"
    if draw(st.integers(0, 7)) == 0:
        how = draw(st.sampled_from(["utf-8-sig", "utf-16", "latin-1", "nul"]))
    data = encoded(text, how)
    if len(data) > 2 and draw(st.integers(0, 7)) == 0:
        data = data[: draw(st.integers(1, len(data) - 1))]
    return data


CELLS = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e400", "-1e308", "", " ", "0x10", "1_0", "--1",
                     "1e", "3.", ".5", "+7", "1,5", '"2"', "q1", "#", "1e-400"]),
    st.text(max_size=12),
    st.integers(-(10**30), 10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(1, 3000).map(lambda k: "9" * k),
)


def shipped_csv_rows(name: str, columns: int) -> list[list[str]]:
    """The header and rows of a shipped path, cut to ``columns`` joints."""
    lines = (MODELS / "paths" / f"{name}.csv").read_text().splitlines()
    return [ln.split(",")[:columns] for ln in lines if ln and not ln.startswith("#")]


@st.composite
def csv_files(draw) -> bytes:
    rows = [list(r) for r in shipped_csv_rows(draw(st.sampled_from(["ur5-demo", "panda-demo"])),
                                               2)]
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["cell", "cell", "cell", "drop cell", "add cell",
                                     "duplicate row", "drop row", "text line", "repeat"]))
        if kind == "repeat" and len(rows) > 10:  # once: rows stay near the bound
            continue
        k = draw(st.integers(0, len(rows) - 1)) if rows else 0
        if kind == "cell" and rows and rows[k]:
            rows[k][draw(st.integers(0, len(rows[k]) - 1))] = draw(CELLS)
        elif kind == "drop cell" and rows and rows[k]:
            rows[k].pop()
        elif kind == "add cell" and rows:
            rows[k].append(draw(CELLS))
        elif kind == "duplicate row" and rows:
            rows.insert(k, list(rows[k]))
        elif kind == "drop row" and rows:
            rows.pop(k)
        elif kind == "text line":
            rows.insert(k, [draw(st.text(max_size=30))])
        elif kind == "repeat" and rows:  # many rows: up to just past the bound
            times = draw(st.sampled_from([2, 50, bounds.CSV_MAX_ROWS // 4 + 2]))
            rows = rows[:1] + [[f"{float(c) + i * 1e-3!r}" if _number(c) else c
                                for c in r] for i in range(times) for r in rows[1:]]
    text = "\n".join(",".join(r) for r in rows) + "\n"
    return draw(as_bytes(text))


def _number(cell: str) -> bool:
    try:
        return math.isfinite(float(cell))
    except ValueError:
        return False


@fuzz_settings(150)
@given(data=csv_files())
@example(data="# caf\xe9\n0,0\n1,1\n".encode("latin-1"))
@example(data="q1,q2\n0,0\n1,1\n".encode("utf-16"))
@example(data=bytes(range(256)) * 8)
@example(data=b"0,0\n" + b"1" * 10**6 + b",1\n")
@example(data=b"0,0\n1,1\x00\n")
@example(data=b"q1,q2\n0,0\n1e400,1\n")
@example(data=b"shoulder_pan\n0.0,-1.57\n0.6,2251799813685247.0\n1.2,-1.5\n")  # knots equal
@example(data=b"0,0\n1e300,1\n2,2\n")
def test_csv_paths(capfd, stubs, data):
    """``project --robot lab2 --path FILE.csv``: the CSV reader, the spline and the path's
    checks against the robot."""
    outcome(capfd, ["project", "--robot", "lab2", "--path", temp_file("wp.csv", data),
                    "--grid", "3"])


# -- TOML scenarios and sweep specs -------------------------------------------------------------
def toml_text(value: dict) -> str:
    """TOML of a scenario-shaped dict: top-level keys, then one table per dict (dicts in
    a table become inline tables); any value hypothesis draws is written."""
    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return ("nan" if math.isnan(v) else "inf" if v == math.inf else "-inf"
                    if v == -math.inf else repr(v))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(str(k))} = {scalar(x)}"
                                   for k, x in v.items()) + "}"
        return json.dumps(str(v))
    head = [f"{json.dumps(str(k))} = {scalar(v)}" for k, v in value.items()
            if not isinstance(v, dict)]
    tables = [f"\n[{json.dumps(str(k))}]\n" + "".join(f"{json.dumps(str(kk))} = {scalar(vv)}\n"
                                                      for kk, vv in v.items())
              for k, v in value.items() if isinstance(v, dict)]
    return "\n".join(head) + "\n" + "".join(tables)


SCENARIOS = sorted(p.stem for p in MODELS.glob("*.toml"))
SPECS = sorted(p.stem for p in (MODELS / "sweeps").glob("*.toml"))

HUGE = [10**7, 2**63, 2**63 - 1, 10**9, 10**12, -1, 0, 1, 1e-9, 1e-300, 1e308, -1e308,
        math.nan, math.inf, -math.inf, 1e12, 1e13, 0.5, 3]
LEAVES = st.one_of(st.sampled_from(HUGE), st.booleans(), st.integers(-(2**70), 2**70),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
VALUES = st.one_of(
    LEAVES,
    st.lists(LEAVES, max_size=8),                                    # wrong types, lengths
    st.lists(st.floats(-10, 10), min_size=0, max_size=8),            # numbers, any length
    st.lists(st.lists(st.floats(-10, 10), max_size=3), max_size=3),  # ragged, nested
    st.dictionaries(st.text(max_size=5), LEAVES, max_size=3),        # a table where a value is
)


#: strings a key may hold instead of its own: the other valid ones, and a typo
CHOICES = {"mode": ["continuous", "sampled", "grid", "random"],
           "method": ["phase-plane", "collocation"],
           "algorithm": ["nominal", "alg1", "alg2", "alg3"],
           "kind": ["computed-torque", "feedforward-pd", "piecewise-linear"],
           "conflict": ["pareto", "paper"],
           "name": ["lab2", "planar2", "ur5", "paper-ellipse", "ur5-demo", "panda-demo"],
           "scenario": ["paper-fig5", "paper-experiment", "paper-fig2", "ur5-payload"]}


@st.composite
def perturbed(draw, key: str, value):
    """A value for ``key`` near its own ``value`` (same type, out of range, another
    length, one bad element, nested), or anything at all."""
    if draw(st.integers(0, 3)) == 0:
        return draw(VALUES)
    if isinstance(value, bool):
        return draw(st.one_of(st.booleans(), LEAVES))
    if isinstance(value, (int, float)):
        return draw(st.one_of(st.sampled_from(HUGE), st.just(value * 2), st.just(-value),
                              st.floats(allow_nan=True, allow_infinity=True),
                              st.integers(-(10**20), 10**20)))
    if isinstance(value, str):
        return draw(st.sampled_from(CHOICES.get(key, []) + [value + "x", ""]))
    if isinstance(value, list):
        items = list(value)
        op = draw(st.sampled_from(["element", "drop", "add", "nest", "empty"]))
        if op == "element" and items:
            items[draw(st.integers(0, len(items) - 1))] = draw(LEAVES)
        elif op == "drop" and items:
            items.pop()
        elif op == "add":
            items.append(items[-1] if items else 1.0)
        elif op == "nest" and items:
            items[0] = [items[0]]
        else:
            items = []
        return items
    if isinstance(value, dict) and value:
        inner = dict(value)
        k = draw(st.sampled_from(sorted(inner)))
        inner[k] = draw(perturbed(k, inner[k]))
        return inner
    return draw(VALUES)


@st.composite
def mutated(draw, base: dict) -> dict:
    """``base`` with 1-3 changes: mostly a key of a table set to a value near its own
    (:func:`perturbed`); sometimes an unknown key, a key or table removed, a table
    replaced by a value."""
    data = json.loads(json.dumps(base))  # a deep copy
    for _ in range(draw(st.integers(1, 3))):
        tables = [k for k, v in data.items() if isinstance(v, dict)]
        kind = draw(st.sampled_from(["set"] * 12 + ["delete", "new key", "table value"]))
        in_table = tables and draw(st.integers(0, 5)) > 0
        where = data[draw(st.sampled_from(tables))] if in_table else data
        keys = sorted(where)
        if kind == "set" and keys:
            key = draw(st.sampled_from(keys))
            where[key] = draw(perturbed(key, where[key]))
        elif kind == "delete" and keys:
            del where[draw(st.sampled_from(keys))]
        elif kind == "new key":
            where[draw(st.sampled_from(["grid", "seed", "noise_q", "delay", "kp", "x"]))] = \
                draw(VALUES)
        elif kind == "table value" and tables:
            data[draw(st.sampled_from(tables))] = draw(LEAVES)
    return data


@st.composite
def scenario_files(draw) -> bytes:
    base = tomllib.loads((MODELS / f"{draw(st.sampled_from(SCENARIOS))}.toml").read_text())
    text = toml_text(draw(mutated(base)))
    if draw(st.integers(0, 11)) == 0:  # nested arrays, below and far above the bound
        depth = draw(st.sampled_from([bounds.TOML_MAX_NESTING - 2, 40, 5000]))
        text += "deep = " + "[" * depth + "]" * depth + "\n"
    return draw(as_bytes(text))


def _scenario(name: str, **changes) -> bytes:
    data = tomllib.loads((MODELS / f"{name}.toml").read_text())
    for dotted, value in changes.items():
        table, key = dotted.split("__")
        data.setdefault(table, {})[key] = value
    return toml_text(data).encode()


@fuzz_settings(200)
@given(data=scenario_files())
@example(data=_scenario("paper-fig5", controller__kp=["a", "b"]))
@example(data=_scenario("paper-fig5", controller__kp=[[1, 2], [3]]))
@example(data=_scenario("paper-fig5", plant__inertia_scale=[[1], [1, 2]]))
@example(data=_scenario("ur5-payload", plant__payload_com=[1, 2]))
@example(data=_scenario("paper-fig5", robot__torque_limits=["x", 1]))
@example(data=_scenario("paper-fig5", limits__acceleration=[[1], [1, 2]]))
@example(data=_scenario("paper-fig5", simulation__seed=-1))
@example(data=_scenario("paper-fig5", simulation__dt=1e-9))
@example(data=_scenario("paper-fig5", simulation__dt=1e308))
@example(data=_scenario("paper-fig5", simulation__duration=1e9))
@example(data=_scenario("paper-fig5", planner__grid=2**63))
@example(data=_scenario("paper-experiment", simulation__substeps=10**9))
@example(data=_scenario("paper-experiment", simulation__noise_q=math.nan))
@example(data=_scenario("paper-fig5", simulation__disturbance=[1e308, 0]))
@example(data=_scenario("paper-fig5", simulation__delay=True))
@example(data=_scenario("paper-fig2", profile__s=[0.0, 1.0, 2.0, 3.0, 4.0]))
@example(data=_scenario("paper-fig2", profile__sdot=[[1], 1, 1, 1, 1]))
@example(data=_scenario("paper-fig5", loop__conflict=5))
@example(data=_scenario("paper-alg3", adaptation__period=math.inf))
@example(data=_scenario("paper-fig5", robot__damping=[1e13, 0]))
@example(data=_scenario("paper-fig5", plant__damping=[1, 2, 3]))
@example(data=_scenario("paper-fig5", path__name="ur5-demo"))
@example(data=_scenario("paper-fig5", robot__name="ur5"))
@example(data=b"name = 5\n")
@example(data=b"")
def test_scenarios(capfd, stubs, data):
    """``simulate FILE.toml``: the scenario's checks, the robot, plant, path and limits
    it builds, and for a hand-made profile the loop's config."""
    outcome(capfd, ["simulate", temp_file("s.toml", data)])


@st.composite
def spec_files(draw) -> bytes:
    base = tomllib.loads((MODELS / "sweeps" / f"{draw(st.sampled_from(SPECS))}.toml")
                         .read_text())
    data = draw(mutated(base))
    if draw(st.booleans()) and isinstance(data.get("axes"), dict):  # ranges, lists
        axis = draw(st.sampled_from(["inertia_scale", "payload_mass", "payload_com", "kp",
                                     "noise_q", "delay", "algorithm", "x"]))
        data["axes"][axis] = draw(st.one_of(
            st.fixed_dictionaries({"from": LEAVES, "to": LEAVES, "num": LEAVES}),
            st.fixed_dictionaries({"from": st.floats(0.1, 2), "to": st.floats(0.1, 2),
                                   "num": st.sampled_from([1, 3, 10**6 + 1, 10**12])}),
            st.lists(LEAVES, max_size=6), st.lists(st.lists(LEAVES, max_size=4), max_size=3),
            LEAVES))
    if draw(st.booleans()):
        data["sample"] = draw(st.fixed_dictionaries(
            {"mode": st.sampled_from(["grid", "random", "x"]),
             "count": st.one_of(st.sampled_from([1, 10, 10**6, 10**7, 0, -1]), LEAVES),
             "seed": st.one_of(st.sampled_from([0, -1, 2**64]), LEAVES),
             "cross": st.one_of(st.just(["algorithm"]), st.lists(LEAVES, max_size=2))}))
    return draw(as_bytes(toml_text(data)))


@fuzz_settings(120)
@given(data=spec_files())
@example(data=b'name = "x"\nscenario = "paper-fig5"\n[axes]\n'
              b'inertia_scale = { from = 0.9, to = 1.1, num = 1000000000000 }\n')
@example(data=b'name = "x"\nscenario = "paper-fig5"\n[sample]\nmode = "random"\ncount = 1000\n'
              b'cross = ["kp"]\n[axes]\nkp = [' + b", ".join(b"%d" % k for k in range(1, 1002))
              + b"]\n")
@example(data=b'name = "x"\nscenario = "paper-fig5"\n[axes]\nnoise_q = [0.1]\n')
@example(data=b'name = "x"\nscenario = "paper-fig5"\n[axes]\nkp = [1e300]\n')
@example(data=b'name = "x"\nscenario = "paper-fig5"\n[sample]\nmode = []\n[axes]\nkp = 1\n')
def test_sweep_specs(capfd, stubs, tmp_path_factory, data):
    """``sweep FILE.toml``: the spec's checks, its cases counted before they are built, its
    base scenario's checks."""
    out = tmp_path_factory.mktemp("out") / "sweep"
    outcome(capfd, ["sweep", temp_file("spec.toml", data), "--out", out])


# -- URDF fragments -----------------------------------------------------------------------------
TWO_LINK = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0" rpy="0 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/>
    <dynamics damping="0.1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="5" velocity="2"/></joint>
</robot>
"""
NUMBERS = re.compile(r'(?<==")[-+0-9.eE ]+(?=")')
ELEMENTS = re.compile(r"<(inertial|mass|inertia|limit|origin|axis|dynamics|child|parent)\b"
                      r"[^>]*?(/>|>.*?</\1>)", re.S)
URDF_VALUES = st.one_of(
    st.sampled_from(["0.02", "2", "0.5", "1e-3", "10", "-0.5", "0 1 0"]),   # plausible
    st.sampled_from(["nan", "inf", "-inf", "1e999", "1e300", "-1", "0", "", "x", "1 2",
                     "0 0 0", "nan 0 0", "1e300 0 0", "-1e-300", "3", "-3"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=8))


def _ur5_urdf() -> str:
    from timescale.robot.urdf import example_robot_urdf

    return example_robot_urdf("ur5").read_text()


@st.composite
def urdf_files(draw) -> tuple[bytes, str]:
    """A URDF text (the two-link arm, or the UR5's) mutated, and the path to plan along."""
    ur5 = draw(st.integers(0, 3)) == 0
    text = _ur5_urdf() if ur5 else TWO_LINK
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["number"] * 5 + ["swap limits", "mimic", "drop element",
                                                       "duplicate joint"]))
        if kind == "number":
            spots = list(NUMBERS.finditer(text))
            m = spots[draw(st.integers(0, len(spots) - 1))]
            text = text[:m.start()] + draw(URDF_VALUES).replace('"', "") + text[m.end():]
        elif kind == "swap limits":
            text = re.sub(r'lower="([^"]*)" upper="([^"]*)"', r'lower="\2" upper="\1"', text,
                          count=1)
        elif kind == "mimic":
            names = re.findall(r'<joint name="([^"]+)" type="(?:revolute|prismatic)"', text)
            if len(names) >= 2:
                text = text.replace(f'<joint name="{names[-1]}" type="revolute">',
                                    f'<joint name="{names[-1]}" type="revolute"><mimic '
                                    f'joint="{names[0]}" multiplier="2"/>', 1)
        elif kind == "drop element":
            spots = list(ELEMENTS.finditer(text))
            m = spots[draw(st.integers(0, len(spots) - 1))]
            text = text[:m.start()] + text[m.end():]
        else:
            m = re.search(r"<joint .*?</joint>", text, re.S)
            text = text[:m.end()] + m.group(0) + text[m.end():]
    return draw(as_bytes(text)), "ur5-demo" if ur5 else "two.csv"


@fuzz_settings(120)
@given(case=urdf_files())
@example(case=(TWO_LINK.replace('izz="0.01"', 'izz="nan"', 1).encode(), "two.csv"))
@example(case=(TWO_LINK.replace('lower="-3" upper="3"', 'lower="3" upper="-3"', 1).encode(),
               "two.csv"))
@example(case=(TWO_LINK.replace('type="revolute"><parent link="l1"/>',
                                'type="revolute"><mimic joint="j1"/><parent link="l1"/>')
               .encode(), "two.csv"))
@example(case=(TWO_LINK.replace('<origin xyz="1 0 0"/>', '<origin xyz="1e300 0 0"/>')
               .encode(), "two.csv"))
@example(case=(TWO_LINK.replace('velocity="2"', 'velocity="-2"', 1).encode(), "two.csv"))
@example(case=(TWO_LINK.replace('effort="10"', 'effort="nan"').encode(), "two.csv"))
@example(case=(TWO_LINK.replace('<axis xyz="0 0 1"/>\n    <limit lower="-3" upper="3" effort="5"',
                                '<axis xyz="0 0 0"/>\n    <limit lower="-3" upper="3" effort="5"')
               .encode(), "two.csv"))  # a zero axis: 0/0 in the tree (found by the fuzz)
def test_urdf_fragments(capfd, stubs, case):
    """``project --robot FILE.urdf``: Pinocchio's parse (urdfdom's "Error:" lines folded
    into the one line), the model's checks, the path against the robot."""
    data, path = case
    if path == "two.csv":
        path = temp_file("two.csv", b"0,0\n0.5,0.3\n1,0.1\n")
    outcome(capfd, ["project", "--robot", temp_file("arm.urdf", data), "--path", path,
                    "--grid", "3"])


# -- the inputs that hung or exhausted memory, without stubs ---------------------------------------
HANG_PRONE = [
    ["plan", "--robot", "lab2", "--path", "paper-ellipse", "--grid", "10000000"],
    ["project", "--robot", "lab2", "--path", "paper-ellipse", "--grid", "10000000"],
    ["plan", "--robot", "lab2", "--path", "paper-ellipse", "--method", "collocation",
     "--grid", "100000"],
    ["plan", "--robot", "lab2", "--path", "paper-ellipse", "--dt", "1e-9", "--out", "{tmp}/x.csv"],
    ["simulate", "{substeps}"],
    ["simulate", "{grid}"],
    ["sweep", "{sweep}", "--out", "{tmp}/out"],
]


def test_hang_prone_inputs_in_a_subprocess(tmp_path):
    """The inputs that hung (substeps 10^9, collocation on 10^5 cells, 3e9 CSV rows) or
    allocated without bound (a 10^7 grid took 23 GB before the OOM killer; a 10^12-case
    sweep) run through the real command line, unstubbed, in one child process limited to
    4 GB of address space and 120 s: each exits 2 with one line."""
    files = {"substeps": _scenario("paper-experiment", simulation__substeps=10**9),
             "grid": _scenario("paper-fig5", planner__grid=10**7),
             "sweep": b'name = "x"\nscenario = "paper-fig5"\n[axes]\n'
                      b"inertia_scale = { from = 0.9, to = 1.1, num = 1000000000000 }\n"}
    names = {"tmp": str(tmp_path)}
    for key, data in files.items():
        (tmp_path / f"{key}.toml").write_bytes(data)
        names[key] = str(tmp_path / f"{key}.toml")
    runs = [[a.format(**names) for a in args] for args in HANG_PRONE]
    script = textwrap.dedent(f"""
        import contextlib, io, json, resource, sys, time
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
        from timescale.app.cli import main
        out = []
        for args in {runs!r}:
            err = io.StringIO()
            start = time.perf_counter()
            with contextlib.redirect_stderr(err):
                status = main(args)
            out.append([args, status, err.getvalue(), time.perf_counter() - start])
        print(json.dumps(out))
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    for args, status, err, elapsed in json.loads(res.stdout.splitlines()[-1]):
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1 and lines[0].startswith("error: "), (args, err)
        assert "timescale.bounds." in lines[0] and elapsed < TIME_BOUND, (args, lines, elapsed)
