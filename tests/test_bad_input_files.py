"""Every mistake in a file or a value a user gives is one clean error (issue 21, item 3):
exit 2, one line ``error: ...; hint: ...`` naming the value and what was expected, before
any large allocation, for the inputs an outside audit found exiting 1, hanging or
silently accepted: CSV paths, TOML scenarios and sweep specs, URDF files, and the size
arguments of ``plan``, ``project`` and ``simulate``.  The bounds are those of
:mod:`timescale.bounds`, named in the message."""

from __future__ import annotations

import math
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from timescale import bounds
from timescale.app.cli import main
from timescale.data import models_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MODELS = models_dir()


# -- helpers ---------------------------------------------------------------------------
def toml_text(value: dict, table: str = "") -> str:
    """A TOML text of ``value`` (tables of scalars, lists and inline tables), so that a
    scenario can be changed as data and written back; non-finite floats as TOML's own."""
    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                                "-inf" if v == -math.inf else repr(v))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        return "{" + ", ".join(f"{k} = {scalar(x)}" for k, x in v.items()) + "}"
    head = [f"{k} = {scalar(v)}" for k, v in value.items() if not isinstance(v, dict)
            or table == "inline"]
    tables = [f"\n[{k}]\n" + toml_text(v, "inline") for k, v in value.items()
              if isinstance(v, dict) and table != "inline"]
    return "\n".join(head) + "\n" + "".join(tables)


def scenario(name: str) -> dict:
    """A shipped scenario as data."""
    return tomllib.loads((MODELS / f"{name}.toml").read_text())


def write(tmp_path: Path, name: str, content: str | bytes | dict) -> str:
    file = tmp_path / name
    if isinstance(content, dict):
        content = toml_text(content)
    if isinstance(content, str):
        content = content.encode()
    file.write_bytes(content)
    return str(file)


def refused(capfd, args: list[str], *fragments: str, code: int = 2) -> str:
    """Run the command line in this process: it exits ``code`` with one stderr line
    ``error: ...; hint: ...`` holding every fragment, and no traceback; the line."""
    status = main([str(a) for a in args])
    err = capfd.readouterr().err
    lines = err.strip().splitlines()
    assert status == code, err
    assert len(lines) == 1 and lines[0].startswith("error: ") and "; hint: " in lines[0], err
    assert "internal error" not in err and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def project_csv(path: str) -> list[str]:
    return ["project", "--robot", "lab2", "--path", path, "--grid", "5"]


GOOD_CSV = "q1,q2\n0,0\n0.5,0.3\n1,0.1\n"


# -- text that is not UTF-8, binary, too large --------------------------------------------
@pytest.mark.parametrize("kind,data,message", [
    ("latin-1", "# caf\xe9\n0,0\n1,1\n".encode("latin-1"),
     "is not UTF-8 text: byte 0xe9 at offset 5"),
    ("UTF-16", GOOD_CSV.encode("utf-16"), "is UTF-16 text, not UTF-8"),
    ("binary", bytes(range(256)) * 8, "is not UTF-8 text: byte 0x80 at offset 128"),
    ("NUL", b"0,0\n1,1\x00\n", "holds a NUL byte at offset 7: a binary file"),
])
def test_csv_not_utf8(tmp_path, capfd, kind, data, message):
    refused(capfd, project_csv(write(tmp_path, "wp.csv", data)), message, "hint: save it as UTF-8")


def test_csv_with_a_byte_order_mark_is_read(tmp_path, capfd):
    """UTF-8 with a byte-order mark (what spreadsheets write) is UTF-8: read as such."""
    assert main(project_csv(write(tmp_path, "wp.csv", GOOD_CSV.encode("utf-8-sig")))) == 0


@pytest.mark.parametrize("kind,data,message", [
    ("latin-1", ("# caf\xe9\n" + (MODELS / "paper-fig5.toml").read_text()).encode("latin-1"),
     "is not UTF-8 text: byte 0xe9"),
    ("UTF-16", (MODELS / "paper-fig5.toml").read_bytes().decode().encode("utf-16"),
     "is UTF-16 text, not UTF-8"),
    ("nested", ((MODELS / "paper-fig5.toml").read_text() + "x = " + "[" * 100_000
                + "]" * 100_000 + "\n").encode(), "deeper than 16 levels "
     "(timescale.bounds.TOML_MAX_NESTING)"),
    ("nested below Python's recursion limit", ((MODELS / "paper-fig5.toml").read_text()
                                               + "x = " + "[" * 40 + "]" * 40 + "\n").encode(),
     "TOML_MAX_NESTING"),
    # dotted keys: the parser builds 10^5 nested tables without recursing, and the depth
    # check itself recursed (RecursionError, exit 1: the outside audit of this issue)
    ("dotted keys 10^5 deep", ((MODELS / "paper-fig5.toml").read_text() + "[" + ".".join(
        ["x"] * 100_000) + "]\ny = 1\n").encode(), "deeper than 16 levels"),
])
def test_scenario_not_utf8_or_nested(tmp_path, capfd, kind, data, message):
    refused(capfd, ["simulate", write(tmp_path, "s.toml", data)], message)


def test_sweep_spec_not_utf8(tmp_path, capfd):
    spec = 'name = "x"\nscenario = "paper-fig5"\n# caf\xe9\n[axes]\nkp = [1.0, 2.0]\n'
    refused(capfd, ["sweep", write(tmp_path, "s.toml", spec.encode("latin-1")), "--out",
                    tmp_path / "out"], "sweep spec", "is not UTF-8 text")


def test_files_larger_than_the_bound(tmp_path, capfd):
    big = b"#" * (bounds.INPUT_FILE_MAX_BYTES + 1)
    for args in (project_csv(write(tmp_path, "wp.csv", big)),
                 ["simulate", write(tmp_path, "s.toml", big)],
                 ["project", "--robot", write(tmp_path, "r.urdf", big), "--path",
                  "paper-ellipse"]):
        refused(capfd, args, f"larger than {bounds.INPUT_FILE_MAX_BYTES} bytes "
                "(timescale.bounds.INPUT_FILE_MAX_BYTES)")


# -- CSV sizes ---------------------------------------------------------------------------
def test_csv_cell_of_a_million_digits(tmp_path, capfd):
    line = refused(capfd, project_csv(write(tmp_path, "wp.csv", "0,0\n" + "1" * 10**6 + ",1\n")),
                   "line 2 has a cell of 1000000 characters", "(timescale.bounds."
                   "CSV_CELL_MAX_CHARS)")
    assert len(line) < 400


def test_csv_rows_and_columns_bounded(tmp_path, capfd):
    rows = "".join(f"{k * 1e-3},{(k % 2) * 1e-3}\n" for k in range(bounds.CSV_MAX_ROWS + 2))
    refused(capfd, project_csv(write(tmp_path, "rows.csv", rows)),
            f"more than {bounds.CSV_MAX_ROWS} waypoints (timescale.bounds.CSV_MAX_ROWS)")
    wide = ",".join(["0"] * (bounds.CSV_MAX_COLUMNS + 1))
    refused(capfd, project_csv(write(tmp_path, "wide.csv", wide + "\n" + wide + "\n")),
            f"has {bounds.CSV_MAX_COLUMNS + 1} columns, more than {bounds.CSV_MAX_COLUMNS}")


def test_many_waypoints_build_no_dense_matrix():
    """A spline through CSV_MAX_ROWS waypoints solves its tridiagonal system in O(K)
    memory: the old code built a dense K x K matrix (800 MB at 10^4, and ~40 s)."""
    from timescale.path.spline import cubic_coefficients

    K = bounds.CSV_MAX_ROWS
    t = np.linspace(0.0, 1.0, K)
    y = np.column_stack([np.sin(7 * t), np.cos(3 * t)])
    tracemalloc.start()
    try:
        start = time.perf_counter()
        c = cubic_coefficients(t, y, "clamped")
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6 and elapsed < 10, (peak, elapsed)
    h = np.diff(t)[:, None]
    assert np.abs(c[:, 0] + h * (c[:, 1] + h * (c[:, 2] + h * c[:, 3])) - y[1:]).max() < 1e-12


@pytest.mark.parametrize("end_condition", ["clamped", "natural"])
def test_tridiagonal_spline_equals_the_dense_solve(rng, end_condition):
    """The second derivatives at the knots equal those of the dense system, built and
    solved independently here (np.linalg.solve), to round-off; and the spline is C2."""
    from timescale.path.spline import cubic_coefficients

    for K in (2, 3, 4, 9, 40):
        t = np.cumsum(rng.uniform(0.05, 1.0, K))
        y = rng.normal(size=(K, 3))
        d0, d1 = rng.normal(size=3), rng.normal(size=3)
        h = np.diff(t)
        slope = np.diff(y, axis=0) / h[:, None]
        A, b = np.zeros((K, K)), np.zeros((K, 3))
        for k in range(1, K - 1):
            A[k, k - 1:k + 2] = h[k - 1], 2 * (h[k - 1] + h[k]), h[k]
            b[k] = 6 * (slope[k] - slope[k - 1])
        if end_condition == "natural":
            A[0, 0] = A[-1, -1] = 1.0
        else:
            A[0, :2], b[0] = (2 * h[0], h[0]), 6 * (slope[0] - d0)
            A[-1, -2:], b[-1] = (h[-1], 2 * h[-1]), 6 * (d1 - slope[-1])
        m = np.linalg.solve(A, b)
        c = cubic_coefficients(t, y, end_condition, d0, d1)
        assert np.abs(2 * c[:, 2] - m[:-1]).max() <= 1e-10 * max(1, np.abs(m).max())
        end_dd = 2 * c[:, 2] + 6 * h[:, None] * c[:, 3]
        assert np.abs(end_dd - m[1:]).max() <= 1e-10 * max(1, np.abs(m).max())


# -- scenario values -----------------------------------------------------------------------
CASES = [
    # (scenario, table, key, value, message)
    ("paper-fig5", "controller", "kp", ["a", "b"], "[controller] key 'kp' is ['a', 'b'], "
     "expected a finite number or a list of them (one per joint) > 0"),
    ("paper-fig5", "controller", "kp", [[1, 2], [3]], "key 'kp' is [[1, 2], [3]]"),
    ("paper-fig5", "controller", "kv", [1, [2]], "key 'kv' is [1, [2]]"),
    ("paper-fig5", "plant", "inertia_scale", ["x", 1], "key 'inertia_scale' is ['x', 1]"),
    ("paper-fig5", "plant", "inertia_scale", [[1], [1, 2]], "key 'inertia_scale'"),
    ("paper-fig5", "plant", "inertia_scale", 0.0, "key 'inertia_scale' is 0.0, expected "
     "a finite number or a list of them (one per joint) > 0"),
    ("ur5-payload", "plant", "payload_com", ["x", 0, 0], "key 'payload_com' is ['x', 0, 0], "
     "expected 3 finite numbers (m)"),
    ("ur5-payload", "plant", "payload_com", [1, 2], "key 'payload_com' is [1, 2]"),
    ("ur5-payload", "plant", "payload_mass", -3.0, "key 'payload_mass' is -3.0, expected a "
     "finite number >= 0"),
    ("paper-fig5", "robot", "torque_limits", ["x", 1], "[robot] key 'torque_limits'"),
    ("paper-fig5", "robot", "torque_limits", [[1], [1, 2]], "[robot] key 'torque_limits'"),
    ("paper-fig5", "limits", "acceleration", ["x", 1], "[limits] key 'acceleration' is "
     "['x', 1], expected a list of finite numbers > 0"),
    ("paper-fig5", "limits", "acceleration", [[1], [1, 2]], "key 'acceleration'"),
    ("paper-fig5", "simulation", "seed", -1, "key 'seed' is -1, expected an integer >= 0"),
    ("paper-fig5", "simulation", "seed", 2**64, "key 'seed' is 18446744073709551616, expected "
     "an integer >= 0, at most 1e+12 (timescale.bounds.SCENARIO_NUMBER_MAX)"),
    ("paper-fig5", "simulation", "dt", 1e-9, "duration 8.0 / dt 1e-09 is 8e+09 RK4 steps, "
     f"more than {bounds.SIMULATION_MAX_STEPS} (timescale.bounds.SIMULATION_MAX_STEPS)"),
    ("paper-fig5", "simulation", "dt", 1e308, "key 'dt' is 1e+308, expected a finite number "
     "> 0, at most 1e+12 in size (timescale.bounds.SCENARIO_NUMBER_MAX)"),
    ("paper-fig5", "simulation", "dt", 9.0, "dt 9.0 is longer than duration 8.0"),
    ("paper-fig5", "simulation", "duration", 1e9, "is 1e+12 RK4 steps, more than"),
    ("paper-fig5", "simulation", "duration", 1e308, "key 'duration' is 1e+308"),
    ("paper-fig5", "simulation", "duration", math.inf, "key 'duration' is inf"),
    ("paper-fig5", "planner", "grid", 10**7, "[planner] grid 10000000 is more than 100000 "
     "cells for phase-plane (timescale.bounds.MAX_GRID['phase-plane'])"),
    ("paper-fig5", "planner", "grid", 2**63, "key 'grid' is 9223372036854775808, expected an "
     "integer >= 4, at most 1e+12"),
    ("paper-fig5", "planner", "grid", 2, "key 'grid' is 2, expected an integer >= 4"),
    ("paper-experiment", "simulation", "substeps", 10**9, "substeps 1000000000 is more than "
     f"{bounds.SUBSTEPS_MAX} (timescale.bounds.SUBSTEPS_MAX)"),
    # silently accepted before
    ("paper-experiment", "simulation", "noise_q", -1, "key 'noise_q' is -1, expected a "
     "finite number >= 0"),
    ("paper-experiment", "simulation", "noise_q", math.nan, "key 'noise_q' is nan"),
    ("paper-fig5", "simulation", "disturbance", [math.nan, 0], "key 'disturbance' is "
     "[nan, 0], expected a finite number or a list of them"),
    ("paper-fig5", "simulation", "disturbance", [1e308, 0], "SCENARIO_NUMBER_MAX"),
    ("paper-fig5", "simulation", "noise_q", 0.01, "[simulation] noise_q = 0.01: noise and "
     "delay are read in sampled mode only, and mode is 'continuous'"),
    ("paper-fig5", "simulation", "delay", True, "[simulation] delay = true: noise and delay"),
    ("paper-fig2", "profile", "s", [0.0, 1.0], "[profile] s has 2 values and sdot 5"),
    ("paper-fig2", "profile", "s", ["a", 1.0, 2.0, 3.0, 4.0], "key 's' is ['a', 1.0"),
    ("paper-fig2", "profile", "sdot", [[1], 1, 1, 1, 1], "key 'sdot' is [[1], 1, 1, 1, 1]"),
    ("paper-fig2", "profile", "s", [0.0, 3.0, 2.0, 5.0, 6.283185307179586],
     "[profile] s decreases from 3.0 to 2.0"),
    ("paper-fig2", "profile", "s", [0.0, 0.5, 0.6, 0.8, 1.0],
     "[profile] s runs from 0.0 to 1.0: expected the interval of path 'paper-ellipse', "
     "from 0.0 to 6.283185307179586"),
    ("paper-fig2", "profile", "s", [-1.0, 3.0, 3.0, 5.0, 6.283185307179586],
     "[profile] s runs from -1.0"),
    # silently accepted at the second audit
    ("paper-fig5", "plant", "payload_com", [0.0, 0.05, 0.0], "[plant] payload_com = [0.0, "
     "0.05, 0.0] without a payload_mass: expected a mass > 0 (kg)"),
    ("paper-fig5", "loop", "beta", 2.0, "beta = 2.0: expected a weight from 0 (low-pass the "
     "nominal speed) to 1 (track its path acceleration)"),
    ("paper-alg3", "adaptation", "period", 1e-9, "adaptation period 1e-09 s is shorter than "
     "the loop's time step dt = 0.001 s"),
]


@pytest.mark.parametrize("base,table,key,value,message", CASES,
                         ids=[f"{c[2]}={c[3]!r}"[:40] for c in CASES])
def test_scenario_values(tmp_path, capfd, base, table, key, value, message):
    data = scenario(base)
    data.setdefault(table, {})[key] = value
    start = time.perf_counter()
    refused(capfd, ["simulate", write(tmp_path, "s.toml", data)], message)
    assert time.perf_counter() - start < 30  # refused before planning or running


def test_sampled_steps_count_the_substeps(tmp_path, capfd):
    """steps = duration / dt x substeps: 100 s / 0.017 s x 500 = 2.94e6 RK4 steps."""
    data = scenario("paper-experiment")
    data["simulation"].update(duration=100.0, substeps=500)
    refused(capfd, ["simulate", write(tmp_path, "s.toml", data)], "[simulation] duration "
            "100.0 / dt 0.017 x substeps 500 is 2.94e+06 RK4 steps, more than 1000000")


def test_adaptation_rounds_bounded(tmp_path, capfd):
    """Algorithm 3 re-plans once a period (once a sample at most): 100 s at a 1 ms period
    are 10^5 re-plans (lab2 took 36 s for 3000), refused; also when --algorithm alg3
    overrides the scenario's loop."""
    message = ("[simulation] duration 100.0 / [adaptation] period 0.001 is 1e+05 re-plans of "
               f"Algorithm 3, more than {bounds.ADAPTATION_MAX_ROUNDS} (timescale.bounds."
               "ADAPTATION_MAX_ROUNDS)")
    data = scenario("paper-alg3")
    data["simulation"]["duration"], data["adaptation"]["period"] = 100.0, 0.001
    refused(capfd, ["simulate", write(tmp_path, "a.toml", data)], message)
    data = scenario("paper-fig5")
    data["simulation"]["duration"], data["adaptation"] = 100.0, {"period": 0.001}
    refused(capfd, ["simulate", write(tmp_path, "b.toml", data), "--algorithm", "alg3"],
            message)


def test_shipped_scenarios_and_specs_pass_the_checks():
    """The new checks refuse none of the shipped files (they are what the checks admit)."""
    from timescale.simulation.scenario import load_scenario, scenario_names
    from timescale.sweeps.spec import load_sweep_spec, sweep_names

    assert len(scenario_names()) >= 8 and len(sweep_names()) >= 2
    for name in scenario_names():
        load_scenario(name)
    for name in sweep_names():
        load_sweep_spec(name)


# -- sweep specs -------------------------------------------------------------------------
SPEC = 'name = "x"\nscenario = "paper-fig5"\n'


@pytest.mark.parametrize("body,message", [
    ("[axes]\ninertia_scale = { from = 0.9, to = 1.1, num = 1000000000000 }\n",
     "[axes] make 1000000000000 cases, more than 1000000 (timescale.bounds.SWEEP_MAX_CASES)"),
    ("[axes]\ninertia_scale = { from = 0.9, to = 1.1, num = 1000 }\n"
     "kp = { from = 1, to = 100, num = 1001 }\n", "make 1001000 cases"),
    ('[sample]\nmode = "random"\ncount = 1000\ncross = ["kp", "kv"]\n[axes]\n'
     f"kp = {list(range(1, 1001))}\nkv = {list(range(1, 1002))}\n",
     "[sample] cross makes 1001000000 cases, more than 1000000"),
    ("[axes]\nkp = [1e300]\n", "has value 1e+300, expected at most 1e+12 in size"),
    ("[axes]\npayload_com = [[0, 0, 1e13]]\n", "expected 3 finite numbers (m)"),
    ('[sample]\nmode = "random"\ncount = 3\nseed = 18446744073709551616\n[axes]\n'
     "kp = { from = 1, to = 100 }\n", "[sample] seed is 18446744073709551616, expected an "
     "integer from 0 to 1e+12"),
])
def test_sweep_cases_counted_before_they_are_built(tmp_path, capfd, body, message):
    start = time.perf_counter()
    refused(capfd, ["sweep", write(tmp_path, "s.toml", SPEC + body), "--out",
                    tmp_path / "out"], message)
    assert time.perf_counter() - start < 10 and not (tmp_path / "out").exists()


def test_many_distinct_axis_values_are_checked_fast(tmp_path):
    """Distinct values are checked in linear time (the list was searched per value)."""
    from timescale.sweeps.spec import load_sweep_spec

    values = ", ".join(f"{1 + k * 1e-6!r}" for k in range(100_000))
    start = time.perf_counter()
    spec = load_sweep_spec(write(tmp_path, "s.toml", SPEC + f"[axes]\nkp = [{values}]\n"))
    assert len(spec.cases) == 100_000 and time.perf_counter() - start < 20


# -- command-line sizes ----------------------------------------------------------------------
@pytest.mark.parametrize("args,message", [
    (["plan", "--robot", "lab2", "--path", "paper-ellipse", "--grid", "10000000"],
     "--grid 10000000: expected an integer from 4 to 100000 for method phase-plane "
     "(timescale.bounds.MAX_GRID['phase-plane'])"),
    (["plan", "--robot", "lab2", "--path", "paper-ellipse", "--grid", str(2**63)],
     "--grid 9223372036854775808: expected an integer from 4 to 100000"),
    (["plan", "--robot", "lab2", "--path", "paper-ellipse", "--method", "collocation",
      "--grid", "100000"], "--grid 100000: expected an integer from 4 to 5000 for method "
     "collocation (timescale.bounds.MAX_GRID['collocation'])"),
    (["plan", "--robot", "lab2", "--path", "paper-ellipse", "--dt", "nan"],
     "--dt nan: expected a finite time step > 0 (s)"),
    (["project", "--robot", "lab2", "--path", "paper-ellipse", "--grid", "10000000"],
     "--grid 10000000: expected an integer from 2 to 100000 (timescale.bounds."
     "PROJECT_MAX_POINTS)"),
    (["project", "--robot", "lab2", "--path", "paper-ellipse", "--grid", str(2**63)],
     "PROJECT_MAX_POINTS"),
])
def test_command_line_sizes(capfd, args, message):
    start = time.perf_counter()
    refused(capfd, args, message)
    assert time.perf_counter() - start < 10


def test_csv_trajectory_rows_bounded(tmp_path, capfd):
    """3e9 rows at --dt 1e-9 are refused after the plan and before any row is made."""
    out = tmp_path / "x.csv"
    refused(capfd, ["plan", "--robot", "lab2", "--path", "paper-ellipse", "--dt", "1e-9",
                    "--out", out], "dt 1e-09 s: the trajectory's 3.054 s make 3.05e+09 rows "
            f"of '{out}', more than {bounds.TRAJECTORY_CSV_MAX_ROWS} (timescale.bounds."
            "TRAJECTORY_CSV_MAX_ROWS)", "hint: a longer --dt, or a .npz file")
    assert not out.exists() and not Path(f"{out}.json").exists()


def test_the_api_bounds_the_grid_and_the_csv_rows_too(tmp_path):
    """plan(grid=...) and Trajectory.save(dt=...) hold the same bounds as the CLI: a
    library user's 10^7 cells are refused before anything is projected (the CLI checked
    its --grid, the API did not: a 10^7 grid reached 23 GB), and 3e9 CSV rows before any
    is made."""
    from timescale import TimescaleError, load_path, load_robot, plan

    robot, path = load_robot("lab2"), load_path("paper-ellipse")
    start = time.perf_counter()
    for method, grid in (("phase-plane", 10**7), ("collocation", 100_000),
                         ("phase-plane", 3), ("phase-plane", 1.5e3), ("phase-plane", True)):
        with pytest.raises(TimescaleError, match=rf"grid {grid!r}: expected an integer from "
                           rf"4 to {bounds.MAX_GRID[method]} for method {method}"):
            plan(robot, path, method=method, grid=grid)
    assert time.perf_counter() - start < 5
    traj = plan(robot, path, grid=100).trajectory
    with pytest.raises(TimescaleError, match=r"dt 1e-09 s: .* rows"):
        traj.save(tmp_path / "x.csv", dt=1e-9)
    assert not (tmp_path / "x.csv").exists()


# -- URDF ----------------------------------------------------------------------------------
URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="{lower}" upper="{upper}" effort="10" velocity="2"/></joint>
  <joint name="j2" type="{type2}"><parent link="l1"/><child link="l2"/>
    <origin xyz="{x2} 0 0"/><axis xyz="0 0 1"/>{mimic}
    <limit lower="-3" upper="3" effort="5" velocity="2"/></joint>
</robot>
"""


def urdf(tmp_path: Path, izz="0.01", lower="-3", upper="3", type2="revolute", x2="1",
         mimic="") -> str:
    return write(tmp_path, "two.urdf", URDF.format(izz=izz, lower=lower, upper=upper,
                                                   type2=type2, x2=x2, mimic=mimic))


PATH2 = "0,0\n0.5,0.3\n1,0.1\n"


@pytest.mark.parametrize("options,message", [
    ({"izz": "nan"}, "could not be parsed: Error: Inertial: inertia element izz is not a "
     "valid double"),
    ({"izz": "1e999"}, "izz is not a valid double"),
    ({"lower": "3", "upper": "-3"}, "joint 'j1' has lower limit 3 above its upper limit -3: "
     "expected lower <= upper"),
    ({"x2": "1e300"}, "not a finite number of at most 1e+12 (timescale.bounds."
     "URDF_NUMBER_MAX)"),
    ({"mimic": '<mimic joint="j1" multiplier="2" offset="0"/>'},
     "joint 'j2' mimics joint 'j1'; timescale plans independent joints only; hint: lock it "
     "(locked={'j2': value}) or remove its <mimic> element"),
])
def test_urdf_refused(tmp_path, capfd, options, message):
    """urdfdom's own "Error:" lines (the file was planned with zero inertia, exit 0), lower
    above upper (taken as no limit), a mimic joint (planned as independent): refused, and
    nothing but the one line on stderr (urdfdom's lines are folded into it)."""
    refused(capfd, ["plan", "--robot", urdf(tmp_path, **options), "--path",
                    write(tmp_path, "p.csv", PATH2)], message)


def test_urdf_mimic_on_a_fixed_joint_and_locked_mimic_joints_load(tmp_path):
    """A <mimic> on a fixed joint moves nothing (talos_arm's gripper has six): loaded; a
    mimic joint that is locked is no joint of the model: loaded."""
    from timescale import load_robot

    mimic = '<mimic joint="j1" multiplier="2" offset="0"/>'
    assert load_robot(urdf(tmp_path)).n == 2
    assert load_robot(urdf(tmp_path, type2="fixed", mimic=mimic)).n == 1
    assert load_robot(urdf(tmp_path, mimic=mimic), locked={"j2": 0.0}).n == 1
    assert load_robot("talos_arm").n == 7


def test_urdf_lower_equal_upper_still_means_no_limit(tmp_path):
    from timescale import load_robot

    robot = load_robot(urdf(tmp_path, lower="0", upper="0"))
    assert np.isinf(robot.limits.lower[0]) and np.isinf(robot.limits.upper[0])


def test_sweep_workers_bounded(tmp_path, capfd):
    """--workers beyond a few per core is refused before a cluster starts (a billion
    workers hung the command: the outside audit)."""
    start = time.perf_counter()
    refused(capfd, ["sweep", "paper-mass", "--out", tmp_path / "w", "--workers",
                    "1000000000"], "--workers 1000000000: expected an integer from 1 to",
            "SWEEP_MAX_WORKERS_PER_CORE")
    assert time.perf_counter() - start < 10 and not (tmp_path / "w").exists()


@pytest.mark.parametrize("flags", [["--json", "{d}/x.npz", "--out", "{d}/x.npz"],
                                   ["--out", "{d}/x.csv", "--json", "{d}/x.csv.json"],
                                   ["--plot", "{d}/x.png", "--json", "{d}/x.png"]])
def test_one_command_writes_distinct_files(tmp_path, capfd, flags):
    """Two outputs of one command naming the same file are refused before any work (the
    report was written over the trajectory: the outside audit)."""
    refused(capfd, ["plan", "--robot", "lab2", "--path", "paper-ellipse",
                    *(f.format(d=tmp_path) for f in flags)], "expected a file of its own")
    assert not list(tmp_path.iterdir())


def test_no_output_is_a_file_the_command_reads(tmp_path, capfd):
    """plan --path in.csv --out in.csv wrote the trajectory over the user's waypoints, exit 0
    (the second audit): refused, the waypoints kept."""
    waypoints = tmp_path / "in.csv"
    waypoints.write_text(PATH2)
    robot = urdf(tmp_path)
    for flags, what in ((["--out", str(waypoints)], "--out '{w}' is the file --path reads"),
                        (["--json", str(waypoints)], "--json '{w}' is the file --path reads")):
        refused(capfd, ["plan", "--robot", robot, "--path", str(waypoints), *flags],
                what.format(w=waypoints))
    assert waypoints.read_text() == PATH2
    scen = tmp_path / "s.toml"
    scen.write_text((MODELS / "paper-fig5.toml").read_text())
    refused(capfd, ["simulate", str(scen), "--json", str(scen)],
            f"--json '{scen}' is the file scenario reads")
    assert scen.read_text() == (MODELS / "paper-fig5.toml").read_text()


def test_urdf_velocity_zero_is_said_to_mean_no_limit(tmp_path):
    """velocity="0" is read as no velocity limit (Pinocchio's and urdfdom's reading): it
    planned 0.273 s against 0.378 s at 3 rad/s with nothing said (the second audit); now a
    warning names the joint, and none when velocity_limits gives one."""
    import warnings

    from timescale import load_robot

    text = URDF.format(izz="0.01", lower="-3", upper="3", type2="revolute", x2="1", mimic="")
    file = tmp_path / "v0.urdf"
    file.write_text(text.replace('effort="10" velocity="2"', 'effort="10" velocity="0"'))
    with pytest.warns(UserWarning, match=r"joint 'j1' declare velocity=\"0\", read as no "
                                         r"velocity limit"):
        robot = load_robot(str(file))
    assert np.isinf(robot.limits.velocity[0]) and robot.limits.velocity[1] == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_robot(str(file), velocity_limits=[3.0, 2.0]).limits.velocity[0] == 3.0

