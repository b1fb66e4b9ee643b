"""The command line: output files, JSON report, and failures (one 'error:' line with a hint;
exit 2 for bad input, 3 for an infeasible path, 1 for a solver failure or a bug)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run(*args, check=False):
    res = subprocess.run([sys.executable, "-m", "timescale", *args], capture_output=True,
                         text=True)
    if check:
        assert res.returncode == 0, res.stderr
    return res


#: every subcommand, written out here (not read from the parser): the parser must have
#: exactly these, ``timescale --help`` must list each with its one-line help, and
#: README.md's command table must name each
COMMANDS = ("paper", "plan", "simulate", "robots", "project", "export-c", "sweep")


def test_help_names_every_command():
    from timescale.app.parser import _parser

    parser = _parser()
    subcommands = parser._subparsers._group_actions[0].choices
    assert sorted(subcommands) == sorted(COMMANDS)
    out = run("--help", check=True).stdout
    listed = {line.split()[0] for line in out.splitlines()
              if line.startswith("    ") and len(line.split()) > 1}
    assert set(COMMANDS) <= listed, (set(COMMANDS) - listed, out)
    for cmd in COMMANDS:
        res = run(cmd, "--help", check=True)
        assert res.stdout.startswith(f"usage: timescale {cmd} "), (cmd, res.stdout[:80])
        assert "example" in res.stdout, cmd


def test_readme_table_names_every_command():
    """The README's table of commands (its first column) is COMMANDS, in full."""
    import re
    from pathlib import Path

    readme = Path(__file__).resolve().parents[1] / "README.md"
    if not readme.is_file():
        pytest.skip("README.md is not beside the tests (an installed copy of the tests)")
    rows = re.findall(r"^\| `timescale ([a-z-]+)[ `]", readme.read_text(), flags=re.M)
    assert sorted(rows) == sorted(COMMANDS), rows


def test_plan_json_and_outputs(tmp_path):
    csv, png = tmp_path / "plan.csv", tmp_path / "fig3.png"
    res = run("plan", "--robot", "lab2", "--path", "paper-ellipse", "--json", "-", "--out",
              str(csv), "--dt", "0.01", "--plot", str(png), check=True)
    report = json.loads(res.stdout)
    for key in ("traversal_time", "method", "solve_time", "total_time", "grid", "max_torque_ratio",
                "switch_points"):
        assert key in report
    assert report["method"] == "phase-plane" and report["max_torque_ratio"] <= 1 + 1e-6
    assert {"s", "sdot", "kind"} <= set(report["switch_points"][0])
    assert csv.read_text().startswith("t,s,sdot,sddot,q[joint1],q[joint2],qd[joint1],"
                                      "qd[joint2],qdd[joint1],qdd[joint2],tau[joint1],"
                                      "tau[joint2]\n")
    assert png.stat().st_size > 10_000


def test_plan_collocation(tmp_path):
    """Collocation holds its limits at its nodes only; the report says how far the exported
    trajectory exceeds them in between, in the printed lines and in the JSON."""
    res = run("plan", "--robot", "lab2", "--path", "paper-ellipse", "--method", "collocation",
              "--grid", "100", "--json", "-", check=True)
    report = json.loads(res.stdout)
    assert report["method"] == "collocation" and report["max_torque_ratio"] > 1 + 1e-6
    assert any("exceeds its torque" in w for w in report["warnings"])
    res = run("plan", "--robot", "lab2", "--path", "paper-ellipse", "--method", "collocation",
              "--grid", "100", check=True)
    assert "warning: the collocation trajectory exceeds its torque" in res.stderr
    assert "warning:" not in res.stdout     # every warning on stderr (README)


@pytest.mark.parametrize("args,message", [
    (["--robot", "lab3", "--path", "paper-ellipse"], "unknown robot 'lab3'"),
    (["--robot", "ur5", "--path", "ur5-demo", "--acceleration-limits", "1,x"],
     "--acceleration-limits '1,x': expected comma-separated numbers"),
    (["--robot", "ur5", "--path", "ur5-demo", "--acceleration-limits", "1,2"],
     "expected 6 finite values > 0"),
    (["--robot", "lab2", "--path", "paper-ellipse", "--out", "x.txt"], "--out 'x.txt'"),
    (["--robot", "lab2", "--path", "paper-ellipse", "--grid", "2"], "--grid 2"),
    (["--robot", "lab2", "--path", "nowhere.csv"], "unknown path 'nowhere.csv'"),
    (["--robot", "lab2", "--path", "paper-ellipse", "--acceleration-limits", "inf,inf"],
     "expected 2 finite values > 0"),
    (["--robot", "lab2", "--path", "paper-ellipse", "--acceleration-limits", "-1,1"],
     "argument --acceleration-limits: expected one argument (a value that starts with"),
    (["--robot", "lab2", "--path", "paper-ellipse", "--grid", "many"],
     "argument --grid: invalid int value: 'many'"),
    (["--robot", "lab2", "--path", "paper-ellipse", "--out", "/nonexistent/dir/p.csv"],
     "cannot write '/nonexistent/dir/p.csv'"),
])
def test_plan_bad_input(args, message):
    res = run("plan", *args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], res.stderr
    assert "; hint: " in lines[0] or "--help" in lines[0], lines[0]


@pytest.mark.parametrize("args,message", [
    (["--robot", "planar2", "--path", "paper-ellipse", "--torque-scale", "0.2"],
     "no motion is possible"),
    # gravity needs 38.13 N m on shoulder_lift_joint over s in [0.769, 0.833], 1.7 % over
    # the limit 37.5: the admissible speed falls to zero there (a plan would stand still)
    (["--robot", "ur5", "--path", "ur5-demo", "--torque-scale", "0.25"],
     "joint 'shoulder_lift_joint' needs 38.12"),
])
def test_plan_infeasible_exits_3(args, message):
    """No trajectory satisfies the limits: exit 3 (not bad input), one line with a hint;
    --debug adds the traceback."""
    res = run("plan", *args)
    assert res.returncode == 3
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], res.stderr
    assert "; hint: raise the torque limits" in lines[0]
    res = run("--debug", "plan", *args)
    assert res.returncode == 3 and "Traceback (most recent call last)" in res.stderr
    assert res.stderr.strip().splitlines()[-1] == lines[0]


def test_failures_that_are_not_bad_input(monkeypatch, capsys):
    """A solver that fails on valid input exits 1, as does a bug (any other exception),
    each on one line with a hint; neither is reported as bad input."""
    from timescale.app import cli
    from timescale.errors import SolverError

    def solver_fails(args):
        raise SolverError("collocation on 400 cells did not converge: IPOPT says "
                          "Maximum_Iterations_Exceeded")

    def bug(args):
        raise KeyError("oops")

    for fn, code, text in ((solver_fails, 1, "hint: the phase-plane planner"),
                           (bug, 1, "error: internal error (KeyError: 'oops'); hint: this is "
                                    "a bug in timescale")):
        monkeypatch.setitem(cli.COMMANDS, "robots", fn)
        assert cli.main(["robots"]) == code
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and text in err[0], err


def test_simulate_json_keys_exact(tmp_path):
    out = tmp_path / "run.npz"
    res = run("simulate", "paper-fig5", "--json", "-", "--out", str(out), check=True)
    report = json.loads(res.stdout)
    assert list(report) == ["reached_end", "end_reason", "traversal_time",
                            "reference_arrival_time", "plan_traversal_time", "end_error",
                            "max_path_error", "rms_path_error", "max_tracking_error",
                            "saturation_fraction", "min_gamma", "files"]
    assert report["files"] == [str(out)]  # the files it wrote (none of them stdout)
    assert report["reached_end"] is True and report["end_reason"] == "reached the end"
    assert report["end_error"] <= 1e-3 and out.stat().st_size > 1000
    # the traces by name, with units; the final state is where the metrics say
    import numpy as np

    with np.load(out) as data:
        units = json.loads(str(data["units"]))
        assert set(units) <= set(data.files) and units["t"] == "s"
        assert units["q"] == "V" and units["tau"] == "V, applied"  # lab2: volts (paper)
        assert data["q"].shape == (data["t"].size, 2) == data["qd"].shape
        assert data["tau"].shape == (data["t"].size - 1, 2)
        assert list(data["joint_units"]) == ["V", "V"]  # lab2: signals in volts (paper)
        assert json.loads(str(data["metrics"]))["end_error"] == report["end_error"]
        assert data["s"][-1] == pytest.approx(2 * np.pi, abs=1e-9)  # paper-ellipse: s in [0, 2 pi]
    # the robot ends after the reference arrives, which is after the nominal plan's time
    # (the plant is 5 % heavier: Algorithm 2 slows down)
    assert report["plan_traversal_time"] < report["reference_arrival_time"] \
        <= report["traversal_time"]


@pytest.mark.parametrize("text,message", [
    ("name = 'x'\nrobot = 3\n", "top level key 'robot' is 3, expected a table"),
    ("name = 'x'\n[robot]\nname = 'lab3'\n[path]\nname = 'paper-ellipse'\n[controller]\n"
     "kind = 'computed-torque'\nkp = 1\nkv = 1\n[loop]\nalgorithm = 'alg2'\n[simulation]\n"
     "dt = 0.001\nduration = 1.0\n", "unknown robot 'lab3'"),
    ("name = 'x'\n[robot]\nname = 'lab2'\n", "misses required key 'path'"),
    ("name = 'x'\n[robot]\nname = 'lab2'\nmass = 2\n[path]\nname = 'paper-ellipse'\n"
     "[controller]\nkind = 'computed-torque'\nkp = 1\nkv = 1\n[loop]\nalgorithm = 'alg2'\n"
     "[simulation]\ndt = 0.001\nduration = 1.0\n", "[robot] has unknown key 'mass'"),
])
def test_simulate_bad_scenarios(tmp_path, text, message):
    file = tmp_path / "bad.toml"
    file.write_text(text)
    res = run("simulate", str(file))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], res.stderr


def test_paper_main_job(tmp_path):
    """The README's first command: every figure, summary.json, Algorithm 2 far better."""
    out = tmp_path / "results"
    res = run("paper", "--out", str(out), check=True)
    for name in ("fig2_algorithm1.png", "fig3_minimum_time.png", "fig4_nominal_execution.png",
                 "fig5_algorithm2.png", "experiment_algorithm2.png",
                 "experiment_nominal_execution.png", "summary.json"):
        assert (out / name).stat().st_size > 1000, name
    summary = json.loads((out / "summary.json").read_text())
    rows = {r["scenario"]: r for r in summary["scenarios"]}
    assert rows["paper-fig5"]["max_path_error"] * 10 < rows["paper-fig4"]["max_path_error"]
    assert rows["paper-experiment"]["max_path_error"] * 5 < \
        rows["paper-experiment-nominal"]["max_path_error"]
    assert "paper-fig5" in res.stdout and "smaller than nominal" in res.stdout


def test_paper_unwritable_output(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = run("paper", "--out", str(blocker / "sub"))
    assert res.returncode == 2
    assert res.stderr.strip().startswith("error: output directory")


def test_help_imports_no_heavy_library():
    """``timescale --help`` stays fast: the CLI imports CasADi, Pinocchio and matplotlib
    only inside the subcommands."""
    code = ("import sys, timescale.app.cli as c\n"
            "try:\n    c.main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = [m for m in ('casadi', 'pinocchio', 'matplotlib') if m in sys.modules]\n"
            "print('HEAVY:' + ','.join(heavy))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip().splitlines()[-1] == "HEAVY:"


def test_robots_lists_names_dof_and_limits():
    out = run("robots", check=True).stdout
    assert "lab2" in out and "panda" in out and "0.2, 0.2" in out and "87, 87" in out


URDF = """<?xml version="1.0"?>
<robot name="one"><link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="{mass}"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="{effort}" velocity="2"/></joint>
</robot>"""


@pytest.mark.parametrize("case,mass,effort,message", [
    ("negative mass", -1.0, 5.0, "has mass -1.0, expected a mass >= 0"),
    ("zero effort", 1.0, 0.0, "no positive effort limit for joint(s) j1"),
])
def test_bad_urdf(tmp_path, case, mass, effort, message):
    urdf = tmp_path / "one.urdf"
    urdf.write_text(URDF.format(mass=mass, effort=effort))
    waypoints = tmp_path / "wp.csv"
    waypoints.write_text("0\n1\n")
    res = run("plan", "--robot", str(urdf), "--path", str(waypoints))
    assert res.returncode == 2 and message in res.stderr, case


@pytest.mark.parametrize("robot,message", [
    ("/nonexistent/arm.urdf", "URDF file '/nonexistent/arm.urdf' does not exist"),
    ("pandas", "did you mean 'panda'"),
])
def test_bad_robot_names(robot, message):
    res = run("plan", "--robot", robot, "--path", "paper-ellipse")
    assert res.returncode == 2 and message in res.stderr


def test_unparsable_urdf(tmp_path):
    urdf = tmp_path / "broken.urdf"
    urdf.write_text("<robot name='x'><link name='a'>")
    res = run("plan", "--robot", str(urdf), "--path", "paper-ellipse")
    lines = res.stderr.strip().splitlines()
    # one line: the parser's own (C++) complaint is folded into it, not printed before it
    assert res.returncode == 2 and len(lines) == 1 and "could not be parsed" in lines[0]
    assert "XML_ERROR" in lines[0], lines


@pytest.mark.parametrize("text,message", [
    ("0,0\n1,nan\n2,1\n", "waypoint 2, joint 2 is nan"),
    ("0,0,0\n1,1,1\n", "has 3 coordinates but robot 'lab2' has 2 joints"),
    ("0,0\n1,1\n1,1\n2,0\n", "waypoints 2 and 3 are the same point"),
])
def test_bad_waypoint_csv(tmp_path, text, message):
    csv = tmp_path / "wp.csv"
    csv.write_text(text)
    res = run("plan", "--robot", "lab2", "--path", str(csv))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and message in lines[0], res.stderr


def test_help_examples_name_what_exists():
    """Every example in the --help texts runs as printed from any folder: robots, paths,
    scenarios and sweep specs it names are built in (no waypoints.csv that is not there)."""
    import shlex

    from timescale import path_names, robot_names
    from timescale.app import cli
    from timescale.simulation.scenario import scenario_names
    from timescale.sweeps.spec import sweep_names

    parser = cli._parser()
    texts = [parser.epilog] + [p.epilog or "" for p in
                               parser._subparsers._group_actions[0].choices.values()]
    examples = [line.strip() for text in texts for line in text.splitlines()
                if line.strip().startswith("timescale ")]
    assert len(examples) >= 15
    for example in examples:
        words = shlex.split(example)[1:]
        options = dict(zip(words, words[1:]))
        if "--robot" in options:
            assert options["--robot"] in robot_names(), example
        if "--path" in options:
            assert options["--path"] in path_names(), example
        if words[0] == "simulate":
            assert words[1] in scenario_names(), example
        if words[0] == "sweep":
            assert words[1] in sweep_names(), example
        if words[0] == "export-c":
            assert any(w == "--out" and o == words[1] for e in examples
                       for w, o in zip(shlex.split(e), shlex.split(e)[1:])), example
        assert parser.parse_args(words).command == words[0], example
