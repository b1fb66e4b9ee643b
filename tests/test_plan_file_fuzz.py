"""Malformed and tampered plan files, generated (issue 21 item 3): ``export-c`` refuses every
one with one clean error line, in bounded time, and writes nothing.

Two real plans are the starting points, each written by ``timescale plan --out x.npz``: lab2
along the analytic paper-ellipse, and planar2 along a spline through waypoints (its path is
rebuilt from the waypoints in the metadata).  A mutation is a plain tuple (so that a case
found can be frozen as an ``@example``); each is one that must be refused - a change that
leaves the plan what it was (a new ``versions`` entry, a grid that only Algorithm 3 reads,
exported with Algorithm 2) is not generated:

* the file's bytes cut short;
* an array entry made NaN or infinite, an ``s'^2`` made negative, ``s`` scaled or shifted
  (with or without the joint table's ``s``), an entry of the profile or the joint table
  moved by at least 1e-3 of its size (the table is recomputed to 1e-9);
* an array reshaped, emptied, cut by one, given another dtype, or deleted;
* a metadata entry given a value of another type or outside what it may hold, or the
  robot swapped for another (another joint count, or planar2's inertias under lab2's
  plan), a waypoint moved; the metadata or the profile's metadata not a JSON object.

Each example must exit 2 or 3 with exactly one stderr line, starting ``error:`` and
holding ``; hint:``, no traceback and no "internal error", within :data:`TIME_BOUND`, and
leave no output folder.  The 200 examples and the frozen ones run in about 10 s, after
9 s to plan the two starting points.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import time
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from timescale.app.cli import main

#: Seconds one refused export may take (measured: 0.01 s for a file refused as it loads,
#: 0.05-0.3 s for one refused against the rebuilt robot and path).
TIME_BOUND = 10.0

PROFILE = ["profile_s", "profile_xa", "profile_xb", "profile_da", "profile_db"]
ARRAYS = PROFILE + ["profile_mvc_s", "profile_mvc_x", "joint_table"]
TEXTS = ["metadata", "profile_meta"]
NOT_JSON_OBJECTS = ["[1, 2]", "5", "\"plan\"", "null", "true", "{", "", "NaN",
                    "[" * 100_000 + "]" * 100_000]


def _cli(*argv: str) -> tuple[int, str]:
    argv = list(argv)
    if argv[0] == "export-c":   # the gains have no default: small ones, stable at 1 ms
        argv += [*(("--kp", "81") if "--kp" not in argv else ()),
                 *(("--kv", "18") if "--kv" not in argv else ())]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main(argv)
    return status, err.getvalue()


_PLANS: dict[str, tuple[bytes, dict[str, np.ndarray]]] = {}


@pytest.fixture(scope="module", autouse=True)
def bases(tmp_path_factory):
    """The two real plans (bytes and arrays), which export (exit 0) as they are."""
    folder = tmp_path_factory.mktemp("fuzz")
    line = np.linspace([1.3, -0.4], [0.3, 1.1], 8)        # planar2 (l1 = 1, l2 = 0.8)
    c2 = (np.sum(line**2, axis=1) - 1.64) / 1.6
    q2 = np.arccos(c2)
    q1 = np.arctan2(line[:, 1], line[:, 0]) - np.arctan2(0.8 * np.sin(q2), 1 + 0.8 * np.cos(q2))
    np.savetxt(folder / "line.csv", np.column_stack([q1, q2]), delimiter=",", header="q1,q2",
               comments="")
    for robot, path in (("lab2", "paper-ellipse"), ("planar2", str(folder / "line.csv"))):
        file = folder / f"{robot}.npz"
        assert _cli("plan", "--robot", robot, "--path", path, "--grid", "200", "--out",
                    str(file))[0] == 0
        for flags in ([], ["--algorithm", "alg3"]):
            status, err = _cli("export-c", str(file), "--out", str(folder / "out"), *flags)
            assert status == 0, err
        with np.load(file) as data:
            _PLANS[robot] = file.read_bytes(), {k: np.array(data[k]) for k in data.files}
    yield
    _PLANS.clear()


def _meta(arrays: dict, name: str = "metadata") -> dict:
    return json.loads(str(arrays[name]))


def _index(arr: np.ndarray, pos: float) -> int:
    return min(int(pos * arr.size), arr.size - 1)


def mutated(base: str, mutation: tuple) -> bytes | dict[str, np.ndarray]:
    """The plan ``base`` with ``mutation`` applied: its bytes, or its arrays to save."""
    raw, original = _PLANS[base]
    kind, *args = mutation
    if kind == "truncate":
        return raw[:int(args[0] * len(raw))]
    a = {k: v.copy() for k, v in original.items()}
    if kind == "value":                                      # name, position, value
        name, pos, value = args
        a[name].flat[_index(a[name], pos)] = value
    elif kind == "perturb":                                  # name, position, relative
        name, pos, rel = args
        i = _index(a[name], pos)
        a[name].flat[i] += rel * (1.0 + abs(a[name].flat[i]))
    elif kind == "scale_s":                                  # factor, with the table's?
        factor, table = args
        a["profile_s"] = factor * a["profile_s"]
        if table:
            a["joint_table"][:, 0] *= factor
    elif kind == "shift_s":
        a["profile_s"] = a["profile_s"] + args[0]
    elif kind == "reshape":                                  # name, how
        name, how = args
        v = a[name]
        a[name] = {"2d": lambda: v.reshape(1, *v.shape) if v.ndim else v.reshape(1, 1),
                   "drop": lambda: v[:-1], "empty": lambda: v.reshape(-1)[:0],
                   "scalar": lambda: v.reshape(-1)[0], "transpose": lambda: v.T}[how]()
    elif kind == "dtype":                                    # name, dtype
        name, dtype = args
        a[name] = a[name].astype(dtype)
    elif kind == "delete":
        del a[args[0]]
    elif kind in ("meta", "profile_meta"):                   # key, value (KeyError: delete)
        name = "metadata" if kind == "meta" else "profile_meta"
        meta = _meta(a, name)
        key, value = args[:2]
        if value is KeyError:
            del meta[key]
        else:
            meta[key] = value
        a[name] = np.array(json.dumps(meta))
    elif kind == "text":                                     # name, text (or an array)
        a[args[0]] = np.array(args[1], dtype=getattr(args[1], "dtype", None))
    elif kind == "waypoint":                                 # row, column positions, delta
        meta = _meta(a)
        wp = meta["waypoints"]
        wp[_index(np.arange(len(wp)), args[0])][_index(np.arange(2), args[1])] += args[2]
        a["metadata"] = np.array(json.dumps(meta))
    else:
        raise AssertionError(kind)
    return a


# -- the strategies: each draws (base, mutation, alg3) ----------------------------------
positions = st.floats(0.0, 0.999)
far = st.one_of(st.floats(1e-3, 10.0), st.floats(-10.0, -1e-3))
bases_ = st.sampled_from(["lab2", "planar2"])
not_a_number = st.one_of(st.none(), st.booleans(), st.text(max_size=5),
                         st.lists(st.integers(), max_size=2), st.dictionaries(
                             st.text(max_size=3), st.integers(), max_size=1))
not_an_int = st.one_of(not_a_number, st.floats(allow_nan=False).filter(
    lambda v: v != int(v) if np.isfinite(v) else True))
no_number_list = st.one_of(st.none(), st.booleans(), st.text(max_size=5), st.integers(),
                           st.lists(st.integers(1, 9), min_size=3, max_size=7),
                           st.lists(st.integers(1, 9), max_size=1),
                           st.just([0.2, -0.1]), st.just([0.2, float("nan")]),
                           st.just([0.2, "x"]), st.just([[0.2], [0.2]]))


def _array_mutations(base):
    nonfinite = st.sampled_from([np.nan, np.inf, -np.inf])
    return st.one_of(
        st.tuples(st.just("truncate"), st.floats(0.0, 0.9999)),
        st.tuples(st.just("value"), st.sampled_from(PROFILE + ["joint_table"]), positions,
                  nonfinite),
        st.tuples(st.just("value"), st.sampled_from(["profile_mvc_s", "profile_mvc_x"]),
                  positions, st.just(np.nan)),
        st.tuples(st.just("value"), st.sampled_from(["profile_xa", "profile_xb"]), positions,
                  st.floats(-1e3, -1e-12)),
        st.tuples(st.just("perturb"), st.sampled_from(PROFILE + ["joint_table"]), positions,
                  far),
        st.tuples(st.just("scale_s"), st.one_of(st.floats(0.1, 0.999), st.floats(1.001, 10)),
                  st.booleans()),
        st.tuples(st.just("shift_s"), far),
        st.tuples(st.just("reshape"), st.sampled_from(ARRAYS),
                  st.sampled_from(["2d", "drop", "empty", "scalar"])),
        st.tuples(st.just("reshape"), st.just("joint_table"), st.just("transpose")),
        st.tuples(st.just("reshape"), st.sampled_from(TEXTS), st.sampled_from(["2d", "empty"])),
        st.tuples(st.just("dtype"), st.sampled_from(ARRAYS),
                  st.sampled_from(["complex", "U8", "bool", "object"])),
        st.tuples(st.just("text"), st.sampled_from(TEXTS),
                  st.sampled_from([np.array(0.5), np.array(True), np.array(["{}", "{}"]),
                                   np.zeros(3), np.array({"a": 1}, dtype=object)])),
        st.tuples(st.just("delete"), st.sampled_from(ARRAYS + TEXTS)),
        st.tuples(st.just("text"), st.sampled_from(TEXTS), st.sampled_from(NOT_JSON_OBJECTS)),
    ).map(lambda m: (base, m, False))


def _meta_mutations(base):
    other_robots = ["ur5", "panda", "nonexistent-robot", "",
                    "planar2" if base == "lab2" else "lab2"]
    alg2 = st.one_of(
        st.tuples(st.just("meta"), st.just("robot"),
                  st.one_of(not_a_number.filter(lambda v: not isinstance(v, str)),
                            st.sampled_from(other_robots))),
        st.tuples(st.just("meta"), st.sampled_from(["robot", "path", "robot_torque_limits",
                                                    "robot_damping"]), st.just(KeyError)),
        st.tuples(st.just("meta"), st.just("robot_torque_limits"), no_number_list),
        st.tuples(st.just("meta"), st.just("robot_damping"), no_number_list),
        st.tuples(st.just("meta"), st.just("robot_source"),
                  not_a_number.filter(lambda v: v is not None and not isinstance(v, str))),
        st.tuples(st.just("meta"), st.just("path"),
                  st.one_of(not_a_number.filter(lambda v: not isinstance(v, str)), st.just(""),
                            *([st.text(min_size=1, max_size=8).filter(
                                lambda v: v != "paper-ellipse")] if base == "lab2" else []))),
        st.tuples(st.just("meta"), st.just("path_interval"), st.one_of(
            not_a_number.filter(lambda v: v is not None and not isinstance(v, list)),
            st.just([]), st.just([0.0]), st.just([0.0, 1.0, 2.0]), st.just([0.0, "x"]),
            st.tuples(st.just(0.0), far.map(
                lambda d: (2 * np.pi if base == "lab2" else 1.0) + d)).map(list))),
        st.tuples(st.just("meta"), st.just("grid"),
                  st.one_of(not_an_int, st.integers(max_value=0))),
        st.tuples(st.just("meta"), st.just("extra_constraints"),
                  not_a_number.filter(lambda v: v is not None and not isinstance(v, list))),
        st.tuples(st.just("text"), st.just("metadata"), st.sampled_from(NOT_JSON_OBJECTS)),
        st.tuples(st.just("profile_meta"), st.sampled_from(["method", "grid", "binding",
                                                            "switch_points", "info"]),
                  st.one_of(st.just(KeyError), st.just(0), st.just([1]), st.just(None))),
        st.tuples(st.just("text"), st.just("profile_meta"), st.sampled_from(NOT_JSON_OBJECTS)),
        *([st.tuples(st.just("meta"), st.just("waypoints"), st.one_of(
            not_a_number, st.just([[0.1, 0.2], [0.3]]), st.just([[0.1, 0.2, 0.3]] * 3),
            st.just([[0.1, 0.2]]), st.just([0.1, 0.2]), st.just([[0.1, float("nan")]] * 3))),
           st.tuples(st.just("waypoint"), positions, positions, far)]
          if base == "planar2" else []),
    ).map(lambda m: (base, m, False))
    alg3 = st.one_of(
        st.tuples(st.just("meta"), st.just("limits"), st.one_of(
            not_a_number.filter(lambda v: not isinstance(v, dict)),
            st.just({"bogus": 1}), st.just({"velocity": "yes"}),
            st.just({"torque_scale": -1.0}), st.just({"torque_scale": "x"}),
            st.just({"start_speed": float("nan")}), st.just({"acceleration": [1.0]}),
            st.just({"acceleration": [1.0, -1.0]}))),
        st.tuples(st.just("meta"), st.sampled_from(["limits", "grid"]), st.just(KeyError)),
        st.tuples(st.just("meta"), st.just("grid"), st.integers(70_000, 2**63)),
        st.tuples(st.just("meta"), st.just("extra_constraints"),
                  st.lists(st.one_of(st.integers(), st.just({"kind": "tool_speed"})),
                           min_size=1, max_size=2)),
    ).map(lambda m: (base, m, True))
    return st.one_of(alg2, alg3)


cases = bases_.flatmap(lambda b: st.one_of(_array_mutations(b), _meta_mutations(b)))


#: the examples are the same every run (CI is stable); TIMESCALE_FUZZ_EXAMPLES=N runs N
#: random ones instead, to look for new cases (freeze each as an @example)
_N = os.environ.get("TIMESCALE_FUZZ_EXAMPLES")


@settings(max_examples=int(_N) if _N else 200, deadline=timedelta(seconds=TIME_BOUND),
          derandomize=not _N, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(cases)
# the audit's cases (each exited 1, or 0 with broken C), frozen
@example(("lab2", ("truncate", 0.0), False))
@example(("lab2", ("truncate", 0.5), False))
@example(("lab2", ("text", "metadata", "[1, 2]"), False))
@example(("lab2", ("meta", "path", KeyError), False))
@example(("lab2", ("meta", "path", [1]), False))
@example(("planar2", ("meta", "waypoints", [[0.1, 0.2], [0.3]]), False))
@example(("lab2", ("meta", "limits", {"bogus": 1}), True))
@example(("lab2", ("meta", "limits", None), True))
@example(("lab2", ("meta", "grid", 0), True))
@example(("lab2", ("meta", "grid", -5), True))
@example(("lab2", ("meta", "grid", "x"), True))
@example(("lab2", ("meta", "grid", 10**6), True))
@example(("lab2", ("meta", "extra_constraints", 5), True))
@example(("lab2", ("reshape", "profile_s", "2d"), False))
@example(("lab2", ("reshape", "joint_table", "empty"), False))
@example(("lab2", ("meta", "robot", "ur5"), False))
@example(("planar2", ("meta", "robot", "lab2"), False))
@example(("lab2", ("value", "profile_da", 0.5, np.nan), False))
@example(("lab2", ("value", "profile_db", 0.5, np.inf), False))
@example(("lab2", ("value", "profile_s", 0.5, np.nan), False))
@example(("lab2", ("scale_s", 0.5, False), False))
@example(("lab2", ("scale_s", 0.5, True), False))
@example(("lab2", ("shift_s", -1.0), False))
@example(("lab2", ("value", "profile_xa", 0.5, -0.5), False))
@example(("planar2", ("delete", "joint_table"), False))
@example(("planar2", ("waypoint", 0.5, 0.0, 0.3), False))
# a JSON nested 10^5 deep (json raises RecursionError, no ValueError)
@example(("lab2", ("text", "profile_meta", "[" * 100_000 + "]" * 100_000), False))
# found by this strategy while writing the test: a grid past int64 sized the profile table
# (numpy's log2 has no loop for a Python int that large: TypeError, exit 1)
@example(("planar2", ("meta", "grid", 2**63), True))
def test_a_malformed_plan_file_is_refused_cleanly(case):
    base, mutation, alg3 = case
    with tempfile.TemporaryDirectory() as folder:
        file, out = Path(folder) / "plan.npz", Path(folder) / "out"
        content = mutated(base, mutation)
        if isinstance(content, bytes):
            file.write_bytes(content)
        else:
            np.savez(file, **content)
        start = time.perf_counter()
        status, err = _cli("export-c", str(file), "--out", str(out),
                           *(["--algorithm", "alg3"] if alg3 else []))
        took = time.perf_counter() - start
        lines = err.splitlines()
        assert status in (2, 3), (mutation, status, err)
        assert len(lines) == 1 and lines[0].startswith("error: "), (mutation, err)
        assert "; hint: " in lines[0] and "internal error" not in err, (mutation, err)
        assert "Traceback" not in err
        assert took <= TIME_BOUND, (mutation, took)
        assert not out.exists(), mutation
