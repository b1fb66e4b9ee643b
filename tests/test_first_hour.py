"""A new user's first hour (issue 21, item 8): what the commands print and write.

* the plan plot draws each kind of limit's own curve (the torque MVC, the joint-velocity
  curve, acceleration, a tool speed), each checked against an independent computation
  (Pinocchio on the path, the URDF limits), with a legend;
* units: lab2's path error is in volts (models/robots/lab2.toml, the paper's eq. 25),
  in ``simulate``'s table and in a sweep's summary and plots;
* ``project`` prints a1..a4, each equal to Pinocchio's terms on the path;
* the joints' names (as Pinocchio reads the URDF) in the CSV header, the npz and the
  JSON of ``plan``;
* every command's stdout names every file it wrote ("wrote ..."), and each exists;
* ``timescale --version`` is the installed distribution's;
* ``simulate`` prints a rounded table; Algorithm 3's log goes to ``--json`` only.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from timescale import Limits, load_path, load_robot, plan
from timescale.app.plotting import plot_plan
from timescale.planning.constraint_kinds import ToolSpeed
from timescale.tolerances import MVC_X_CAP

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

MODELS = Path(__file__).resolve().parents[1] / "models"


def run(*args, cwd=None, timeout=600):
    res = subprocess.run([sys.executable, "-m", "timescale", *map(str, args)],
                         capture_output=True, text=True, cwd=cwd, timeout=timeout)
    assert res.returncode == 0, res.stderr
    return res


def _wrote(stdout: str) -> list[Path]:
    return [Path(line[len("wrote "):]) for line in stdout.splitlines()
            if line.startswith("wrote ")]


def _files_under(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*") if p.is_file()}


# -- the plan plot ---------------------------------------------------------------------
def _feasible(A, B, C, D, hi, v):
    """Whether some s'' keeps every row ``|A s'' + B v^2 + C v + D| <= hi`` (rows (N, R),
    speeds ``v`` (N,))."""
    rest = B * v[:, None] ** 2 + C * v[:, None] + D
    up, dn = hi - rest, -hi - rest
    tiny = 1e-12 * np.abs(A).max()
    pos, neg = A > tiny, A < -tiny
    safe = np.where(pos | neg, A, 1.0)
    upper = np.where(pos, up / safe, np.where(neg, dn / safe, np.inf)).min(axis=1)
    lower = np.where(pos, dn / safe, np.where(neg, up / safe, -np.inf)).max(axis=1)
    held = np.where(pos | neg, True, (dn <= 0) & (up >= 0)).all(axis=1)
    return held & (lower <= upper)


@pytest.fixture(scope="module")
def planar2_plan():
    """planar2 along the ellipse with torque, joint velocity, acceleration and tool-speed
    (3 m/s at the tip of link 2) limits, each the nearest to binding somewhere (the
    plan's nodes: torque 156, velocity 88, acceleration 271, tool speed 549)."""
    robot = load_robot("planar2")
    tool = ToolSpeed(robot, 3.0, offset=[0.8, 0.0, 0.0])
    return plan(robot, load_path("paper-ellipse"), Limits(acceleration=[15.0, 30.0]),
                extra_constraints=[tool]), robot, tool


def test_plan_plot_draws_every_limit_curve(planar2_plan):
    """Each curve in the phase plane is what its label says, by a computation that is
    not the planner's: the velocity curve is min_i v_max_i / |f'_i(s)| (the robot file's
    limits); at the torque and acceleration curves the s'' interval of those rows alone
    (Pinocchio's rnea / the path's f', f'') closes between 0.999 and 1.001 times the
    drawn speed; on the tool-speed curve Pinocchio's velocity of the tool point is 3 m/s.
    The profile stays under the lowest curve and touches it (within 1e-3)."""
    result, robot, tool = planar2_plan
    fig = plot_plan(result)
    ax = fig.axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    for label in ("torque limits (MVC)", "joint velocity limits", "joint acceleration limits",
                  "tool speed limit", "admissible-region boundary (all limits)",
                  "phase-plane profile"):
        assert label in lines and label in legend, (label, legend)
    s = np.asarray(lines["joint velocity limits"].get_xdata(), float)
    curve = {k: np.asarray(lines[k].get_ydata(), float) for k in lines if k in legend}
    path = result.constraints.dynamics.path
    f, fd, fdd = path(s)
    vmax = np.array([3.0, 4.0])  # models/robots/planar2.toml
    with np.errstate(divide="ignore"):
        np.testing.assert_allclose(curve["joint velocity limits"],
                                   (vmax / np.abs(fd)).min(axis=1), rtol=1e-9)

    model = robot.pinocchio_model
    data = model.createData()
    zero = np.zeros(robot.n)
    g = np.array([pin.computeGeneralizedGravity(model, data, q) for q in f])
    m = np.array([pin.rnea(model, data, q, zero, d) for q, d in zip(f, fd)]) - g
    c = np.array([pin.rnea(model, data, q, d, dd) for q, d, dd in zip(f, fd, fdd)]) - g
    rows = {"torque limits (MVC)": (m, c, robot.damping * fd, g, robot.torque_limits),
            "joint acceleration limits": (fd, fdd, 0 * fd, 0 * fd, np.array([15.0, 30.0]))}
    for label, (A, B, C, D, hi) in rows.items():
        v = curve[label]
        inside = np.isfinite(v) & (v**2 < 0.99 * MVC_X_CAP)  # (at the cap nothing binds)
        assert inside.mean() > 0.7, label
        assert _feasible(A, B, C, D, hi, 0.999 * v)[inside].all(), label
        assert not _feasible(A, B, C, D, hi, 1.001 * v)[inside].any(), label

    jid = model.getJointId(tool.joint)
    v_tool = curve["tool speed limit"]
    speeds = []
    for k in np.flatnonzero(np.isfinite(v_tool))[::50]:
        pin.forwardKinematics(model, data, f[k], fd[k] * v_tool[k])
        v = data.v[jid]
        tip = v.linear + np.cross(v.angular, [0.8, 0.0, 0.0])
        speeds.append(np.linalg.norm(data.oMi[jid].rotation @ tip))
    assert len(speeds) >= 35
    np.testing.assert_allclose(speeds, 3.0, rtol=1e-9)

    lowest = np.min([curve[k] for k in ("torque limits (MVC)", "joint velocity limits",
                                        "joint acceleration limits", "tool speed limit")],
                    axis=0)
    profile = curve["phase-plane profile"]
    assert np.all(profile <= lowest * (1 + 1e-6))
    assert np.any(profile >= lowest * (1 - 1e-3))


# -- units -------------------------------------------------------------------------------
def test_lab2_path_error_is_in_volts_in_simulate(tmp_path):
    """models/robots/lab2.toml says its signals are volts (the paper's eq. 25); simulate's
    table prints each error in V, rounded to 4 significant digits of the JSON's value."""
    assert tomllib.loads((MODELS / "robots" / "lab2.toml").read_text())["units"] == "V"
    report = tmp_path / "run.json"
    out = run("simulate", "paper-fig5", "--json", report).stdout
    metrics = json.loads(report.read_text())
    for key in ("max_path_error", "rms_path_error", "end_error", "max_tracking_error"):
        line = next(x for x in out.splitlines() if x.split()[:1] == [key])
        number, unit = line.split()[1:]
        assert unit == "V", line
        assert float(number) == pytest.approx(metrics[key], rel=5e-4), line
        assert len(re.sub(r"e[-+]\d+$", "", number).replace(".", "").lstrip("0")) <= 4, line
    for key in ("traversal_time", "reference_arrival_time", "plan_traversal_time"):
        line = next(x for x in out.splitlines() if x.split()[:1] == [key])
        assert line.split()[1:] == [f"{metrics[key]:.3f}", "s"], line


SWEEP = """
name = "units"
scenario = "paper-fig5"
batch = 2
[sample]
mode = "grid"
[axes]
inertia_scale = [1.0, 1.1]
algorithm = ["alg2"]
"""


def test_sweep_summary_and_plots_in_the_robots_unit(tmp_path, monkeypatch):
    """A lab2 sweep's summary (stdout, summary.md) and plots give the path error in V,
    never rad; its stdout names every file it wrote, each of which exists."""
    spec = tmp_path / "units.toml"
    spec.write_text(SWEEP)
    out = tmp_path / "sweep"
    res = run("sweep", spec, "--out", out, "--workers", "1")
    assert "path error median (V)" in res.stdout and "(rad)" not in res.stdout
    text = (out / "summary.md").read_text()
    assert "path error max (V)" in text and "rad" not in text
    named = _wrote(res.stdout)
    assert all(p.exists() for p in named), named
    written = _files_under(out)
    assert {p for p in written if "results" not in p.parts} == {
        p for p in named if p.is_file()}
    assert out / "results" in named and any((out / "results").glob("*.parquet"))

    import matplotlib.figure

    from timescale.sweeps.campaign import read_results
    from timescale.sweeps.report import plot_axes
    from timescale.sweeps.spec import load_sweep_spec

    labels = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *a, **k: labels.extend(ax.get_ylabel() for ax in fig.axes))
    plot_axes(read_results(out), load_sweep_spec(spec), tmp_path)
    assert "max path error (V)" in labels, labels


# -- project -----------------------------------------------------------------------------
def test_project_prints_a1_to_a4():
    """``project`` prints a table per coefficient, a1..a4, each equal (to its 4 printed
    digits) to Pinocchio's terms at f(s): a1 = M f', a2 = M f'' + c(f, f'), a3 = D f',
    a4 = g."""
    out = run("project", "--robot", "ur5", "--path", "ur5-demo", "--grid", "5").stdout
    robot, path = load_robot("ur5"), load_path("ur5-demo")
    s = path.grid(5)
    f, fd, fdd = path(s)
    model = robot.pinocchio_model
    data = model.createData()
    zero = np.zeros(robot.n)
    g = np.array([pin.computeGeneralizedGravity(model, data, q) for q in f])
    expected = {"a1": np.array([pin.rnea(model, data, q, zero, d) for q, d in zip(f, fd)]) - g,
                "a2": np.array([pin.rnea(model, data, q, d, dd)
                                for q, d, dd in zip(f, fd, fdd)]) - g,
                "a3": robot.damping * fd, "a4": g}
    lines = out.splitlines()
    assert all(name in lines[0] for name in robot.joint_names)
    for a, want in expected.items():
        k = next(i for i, x in enumerate(lines) if x.startswith(f"{a}(s)"))
        assert lines[k + 1].split() == ["s"] + [f"{a}_{i + 1}" for i in range(robot.n)]
        table = np.array([[float(v) for v in x.split()] for x in lines[k + 2:k + 2 + s.size]])
        np.testing.assert_allclose(table[:, 0], s, atol=5e-5)
        np.testing.assert_allclose(table[:, 1:], want, rtol=5e-4,
                                   atol=5e-4 * np.abs(want).max())


# -- joint names ---------------------------------------------------------------------------
def test_plan_outputs_name_the_urdf_joints(tmp_path):
    """The CSV header names each joint as Pinocchio reads the UR5's URDF
    (``q[shoulder_pan_joint]`` ...), as do the npz's metadata and the JSON report."""
    robot = load_robot("ur5")
    joints = list(pin.buildModelFromUrdf(robot.source).names)[1:]
    csv, npz, report = tmp_path / "p.csv", tmp_path / "p.npz", tmp_path / "p.json"
    run("plan", "--robot", "ur5", "--path", "ur5-demo", "--out", csv, "--dt", "0.05",
        "--json", report)
    header = csv.read_text().splitlines()[0].split(",")
    assert header == ["t", "s", "sdot", "sddot"] + [f"{p}[{j}]" for p in
                                                    ("q", "qd", "qdd", "tau") for j in joints]
    assert json.loads((tmp_path / "p.csv.json").read_text())["joints"] == joints
    assert json.loads(report.read_text())["joints"] == joints
    run("plan", "--robot", "ur5", "--path", "ur5-demo", "--out", npz)
    with np.load(npz) as data:
        meta = json.loads(str(data["metadata"]))
    assert meta["joints"] == joints and meta["joint_units"] == ["rad"] * 6


# -- every file written, named -------------------------------------------------------------
@pytest.mark.parametrize("command", ["plan", "simulate", "project", "paper"])
def test_every_file_written_is_named(tmp_path, command):
    """stdout names every file the command wrote ('wrote FILE'), each of which exists:
    the files named are exactly the files that appeared."""
    args = {
        "plan": ["plan", "--robot", "lab2", "--path", "paper-ellipse", "--out", "p.csv",
                 "--dt", "0.01", "--plot", "p.png", "--json", "p.json"],
        "simulate": ["simulate", "paper-fig5", "--out", "r.npz", "--plot", "r.png",
                     "--json", "r.json"],
        "project": ["project", "--robot", "lab2", "--path", "paper-ellipse", "--out", "a.csv",
                    "--json", "a.json"],
        "paper": ["paper", "--out", "results"],
    }[command]
    res = run(*args, cwd=tmp_path)
    named = {(tmp_path / p).resolve() for p in _wrote(res.stdout)}
    assert named, res.stdout
    assert named == {p.resolve() for p in _files_under(tmp_path)}, res.stdout
    if command == "plan":  # the metadata beside a CSV is named too
        assert (tmp_path / "p.csv.json").resolve() in named
    if command != "paper":  # and the JSON report lists the same files, itself included
        report = json.loads((tmp_path / args[-1]).read_text())
        assert report["files"] == [str(p) for p in _wrote(res.stdout)]


def test_json_names_the_files_when_it_goes_to_stdout(tmp_path):
    res = run("plan", "--robot", "lab2", "--path", "paper-ellipse", "--out", "p.npz",
              "--json", "-", cwd=tmp_path)
    report = json.loads(res.stdout)
    assert report["files"] == ["p.npz"] and (tmp_path / "p.npz").is_file()


# -- version, simulate's table ----------------------------------------------------------------
def test_version_is_the_installed_distributions():
    res = run("--version")
    assert res.stdout.strip() == f"timescale {version('timescale')}"


def test_simulate_prints_a_rounded_table_and_the_log_only_to_json(tmp_path):
    """Algorithm 3's run: no printed line longer than 120 characters (the adaptation was
    one line of 2,000); the whole adaptation summary goes to --json."""
    report = tmp_path / "a3.json"
    out = run("simulate", "paper-alg3", "--json", report).stdout
    assert max(len(line) for line in out.splitlines()) <= 120, out
    adaptation = json.loads(report.read_text())["adaptation"]
    assert {"estimate", "raw_estimate", "replans", "replan_wall_median"} <= set(adaptation)
    assert f"{adaptation['replans']} re-plans" in out
    for name, value in adaptation["estimate"].items():
        assert f"{name} {value:.4g}" in out
