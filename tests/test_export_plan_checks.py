"""export-c checks the plan it exports (issue 21 item 4), and the exported controller follows
each example plan to its end.

A plan file (``timescale plan --out F.npz``) is read as it is: every array finite and of
the shape its metadata implies, ``s`` strictly increasing and spanning the path's interval,
``s'^2 >= 0``, one joint count everywhere, the joint table recomputed from the robot, path
and profile rebuilt from the file (not trusted), and the C file's size bounded (estimated
before anything is generated).  Anything else exits 2 with one ``error: ...; hint: ...``
line naming the value, and writes no file.  The cases are the outside audit's, each of
which exited 1 ("internal error") or 0 with broken C before.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from timescale import load_path, load_robot
from timescale.app.cli import main
from timescale.export import c_file, step
from timescale.export.plan_file import adaptive_export, config_from_file
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.planning.trajectory import NominalTrajectory
from timescale.simulation.adaptive import Adaptation

DRIVER = Path(__file__).parent / "c" / "export_driver.c"
EXAMPLES = {"lab2": "paper-ellipse", "ur5": "ur5-demo", "panda": "panda-demo"}
#: plans of the examples with other limits: name -> (robot, plan flags)
VARIANTS = {"lab2-free-end": ("lab2", ["--end-speed", "max"]),
            "ur5-tool": ("ur5", ["--tool-speed", "0.5"])}


def _cli(*argv: str) -> tuple[int, str]:
    """``timescale ARGV`` in this process: its exit status and what it wrote to stderr."""
    argv = list(argv)
    if argv[0] == "export-c":   # the gains have no default: small ones, stable at 1 ms
        argv += [*(("--kp", "81") if "--kp" not in argv else ()),
                 *(("--kv", "18") if "--kv" not in argv else ())]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main(argv)
    return status, err.getvalue()


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """``robot -> plan file`` of the example plans, each planned once, on first use."""
    folder, made = tmp_path_factory.mktemp("plans"), {}

    def get(robot: str) -> Path:
        if robot not in made:
            file = folder / f"{robot}.npz"
            name, flags = VARIANTS.get(robot, (robot, []))
            assert _cli("plan", "--robot", name, "--path", EXAMPLES[name], "--out",
                        str(file), *flags)[0] == 0
            made[robot] = file
        return made[robot]
    return get


def _arrays(file: Path) -> dict[str, np.ndarray]:
    with np.load(file) as data:
        return {k: np.array(data[k]) for k in data.files}


def _set_meta(a: dict, **changes) -> None:
    meta = json.loads(str(a["metadata"]))
    for key, value in changes.items():
        if value is KeyError:
            del meta[key]
        else:
            meta[key] = value
    a["metadata"] = np.array(json.dumps(meta))


def _set_limits(a: dict, **changes) -> None:
    """The metadata's ``limits`` with ``changes``, the other entries kept."""
    _set_meta(a, limits={**json.loads(str(a["metadata"]))["limits"], **changes})


def _waypoint(a: dict) -> None:
    """A waypoint moved, under a name of its own (a shipped path's name is checked against
    that path's waypoints first)."""
    meta = json.loads(str(a["metadata"]))
    meta["waypoints"][2][0] += 0.3
    meta["path"] = "my-path"
    a["metadata"] = np.array(json.dumps(meta))


def _no_table_and_waypoint(a: dict) -> None:
    del a["joint_table"]
    _waypoint(a)


def _at(name: str, index: int, value: float):
    def change(a: dict) -> None:
        a[name][index] = value
    return change


#: name -> (base plan, mutation of its arrays (None: of its bytes), export-c flags, words
#: the one error line must hold).  The audit's cases, then the joint table's.
CASES = {
    "empty file": ("lab2", b"", [], ["empty", "not a timescale trajectory file"]),
    "truncated file": ("lab2", 0.5, [], ["BadZipFile", "not a timescale trajectory file"]),
    "metadata a list": ("lab2", lambda a: a.update(metadata=np.array("[1, 2]")), [],
                        ["metadata is a JSON list", "expected an object"]),
    "no path": ("lab2", lambda a: _set_meta(a, path=KeyError), [], ["metadata path = None"]),
    "path a list": ("lab2", lambda a: _set_meta(a, path=[1]), [], ["metadata path = [1]"]),
    "ragged waypoints": ("ur5", lambda a: _set_meta(a, waypoints=[[1, 2], [3]]), [],
                         ["metadata waypoints = [[1, 2], [3]]", "rows of finite numbers"]),
    "waypoints of 2 columns": ("ur5", lambda a: _set_meta(a, waypoints=[[0, 1], [1, 0]]),
                               [], ["waypoints have 2 columns", "expected 6"]),
    "unknown limits": ("lab2", lambda a: _set_meta(a, limits={"bogus": 1}),
                       ["--algorithm", "alg3"], ["metadata limits = {'bogus': 1}"]),
    "null limits": ("lab2", lambda a: _set_meta(a, limits=None), ["--algorithm", "alg3"],
                    ["metadata limits = None"]),
    "grid 0": ("lab2", lambda a: _set_meta(a, grid=0), ["--algorithm", "alg3"],
               ["metadata grid = 0", "an integer from 1 to 131072"]),
    "grid -5": ("lab2", lambda a: _set_meta(a, grid=-5), [], ["metadata grid = -5"]),
    "grid 'x'": ("lab2", lambda a: _set_meta(a, grid="x"), ["--algorithm", "alg3"],
                 ["metadata grid = 'x'"]),
    "grid 10^6": ("lab2", lambda a: _set_meta(a, grid=10**6), ["--algorithm", "alg3"],
                  ["metadata grid = 1000000", "from 1 to 131072"]),
    "grid 2^63": ("lab2", lambda a: _set_meta(a, grid=2**63), ["--algorithm", "alg3"],
                  ["metadata grid = 9223372036854775808"]),                # was a TypeError
    "grid 2^17": ("lab2", lambda a: _set_meta(a, grid=2**17), ["--algorithm", "alg3"],
                  ["metadata grid = 131072: expected at most the profile's", " cells"]),
    "extra_constraints 5": ("lab2", lambda a: _set_meta(a, extra_constraints=5),
                            ["--algorithm", "alg3"], ["metadata extra_constraints = 5"]),
    "2-D profile_s": ("lab2", lambda a: a.update(profile_s=a["profile_s"][None, :]), [],
                      ["profile_s is a 2-D array"]),
    "1-D joint_table": ("lab2", lambda a: a.update(joint_table=a["joint_table"][:, 0]), [],
                        ["joint_table is a 1-D array"]),
    "empty joint_table": ("lab2", lambda a: a.update(joint_table=np.zeros((0, 9))), [],
                          ["joint_table", "shape (0, 9)"]),
    "lab2 relabelled ur5": ("lab2", lambda a: _set_meta(a, robot="ur5"), [],
                            ["robot 'ur5' has 6 joints, the plan 2"]),
    "ur5 relabelled lab2": ("ur5", lambda a: _set_meta(a, robot="lab2",
                                                        robot_source="lab2"), [],
                            ["robot 'lab2' has 2 joints, the plan 6"]),
    "NaN in profile_da": ("lab2", _at("profile_da", 5, np.nan), [], ["profile_da[5] = nan"]),
    "inf in profile_da": ("lab2", _at("profile_da", 5, np.inf), [], ["profile_da[5] = inf"]),
    "NaN in profile_db": ("lab2", _at("profile_db", 7, np.nan), [], ["profile_db[7] = nan"]),
    "NaN in profile_s": ("lab2", _at("profile_s", 5, np.nan), [], ["profile_s[5] = nan"]),
    "inf in profile_s": ("lab2", _at("profile_s", -1, np.inf), [],
                         ["profile_s[", "] = inf: expected finite numbers"]),
    "profile_s scaled by 0.5": ("lab2", lambda a: a.update(profile_s=0.5 * a["profile_s"]),
                                [], ["joint_table's s", "the profile from 0.0 to 3.14"]),
    "profile_s shifted by -1": ("lab2", lambda a: a.update(profile_s=a["profile_s"] - 1),
                                [], ["joint_table's s", "the profile from -1.0"]),
    "profile and table scaled": ("lab2", lambda a: (a.update(profile_s=0.5 * a["profile_s"]),
                                                    a["joint_table"].__setitem__(
                                                        (slice(None), 0),
                                                        0.5 * a["joint_table"][:, 0])),
                                 [], ["spans s in [0.0, 3.14", "cover the path's interval"]),
    "negative xa": ("lab2", _at("profile_xa", 3, -0.5), [], ["profile_xa[3] = -0.5",
                                                             "s'^2 >= 0"]),
    "tampered waypoints": ("ur5", _waypoint, [], ["joint table's q differs", "s = "]),
    "tampered waypoints, no table": ("ur5", _no_table_and_waypoint, [], ["no joint_table"]),
    "lab2 relabelled planar2": ("lab2", lambda a: _set_meta(a, robot="planar2"), [],
                                ["metadata joints = ['joint1', 'joint2']", "planar2"]),
    "lab2 relabelled planar2, its joints too": (
        "lab2", lambda a: _set_meta(a, robot="planar2", joints=["shoulder", "elbow"],
                                    joint_units=["rad", "rad"]), [],
        ["joint table's tau differs"]),
    "tampered profile_xb": ("lab2", lambda a: a["profile_xb"].__setitem__(300, 1.01 * a[
        "profile_xb"][300]), [], ["joint table's qd differs"]),
    "tampered table": ("lab2", lambda a: a["joint_table"].__setitem__(  # qdd of joint 1
        (40, 5), a["joint_table"][40, 5] + 1e-3), [], ["joint table's qdd differs"]),
    "torque limits of 3 joints": ("lab2", lambda a: _set_meta(a, robot_torque_limits=[1, 1, 1]),
                                  [], ["robot_damping has 2 values, robot_torque_limits 3"]),
    "--dt 1e308 with alg3": ("lab2", lambda a: None, ["--algorithm", "alg3", "--dt", "1e308"],
                             ["--dt 1e+308", "at most the plan's duration, 3.05"]),  # was exit 1
    "negative friction": ("lab2", lambda a: _set_meta(a, robot_damping=[-1, 0]), [],
                          ["metadata robot_damping = [-1, 0]", ">= 0"]),
    # the outside audit's tampered plans that exported with exit 0
    "inf in profile_mvc_x": ("lab2", lambda a: a["profile_mvc_x"].__setitem__(5, np.inf),
                             [], ["profile_mvc_x[5] = inf", "finite"]),
    "inf in profile_mvc_s": ("lab2", lambda a: a["profile_mvc_s"].__setitem__(5, np.inf),
                             [], ["profile_mvc_s[5] = inf"]),
    "an array plan() does not write": ("lab2", lambda a: a.update(extra=np.zeros(3)), [],
                                       ["holds 'extra', which plan() does not write"]),
    **{f"no {key}": ("ur5", lambda a, key=key: _set_meta(a, **{key: KeyError}), [],
                     [f"the metadata lacks {key}: expected exactly robot, robot_source"])
       for key in ("robot_source", "path_interval", "limits", "torque_limits",
                   "extra_constraints", "method", "grid", "versions", "joints",
                   "joint_units")},
    "an entry plan() does not write": ("lab2", lambda a: _set_meta(a, note="x" * 10**6), [],
                                       ["holds 'note', which plan() does not write"]),
    "robot renamed": ("ur5", lambda a: _set_meta(a, robot="bogus"), [], ["robot = 'bogus'"]),
    "grid above the profile's cells": ("ur5", lambda a: _set_meta(a, grid=3000), [],
                                       ["metadata grid = 3000: expected at most"]),
    "torque limits not the robot's times the scale": (
        "lab2", lambda a: _set_meta(a, torque_limits=[0.1, 0.2]), [],
        ["metadata torque_limits = [0.1, 0.2]", "times torque_scale 1.0"]),
    "torque limits lowered throughout": (
        "lab2", lambda a: _set_meta(a, torque_limits=[0.1, 0.1], robot_torque_limits=[
            0.1, 0.1]), [], ["exceeds its metadata's torque limit of joint", "(0.1) by"]),
    "torque scale halved": (
        "lab2", lambda a: _set_meta(a, torque_limits=[0.1, 0.1], limits={
            "torque_scale": 0.5, "velocity": True, "acceleration": None, "start_speed": 0.0,
            "end_speed": 0.0}), [], ["exceeds its metadata's torque limit"]),
    "torque scale NaN": ("lab2", lambda a: _set_limits(a, torque_scale=float("nan")),
                         [], ["metadata limits torque_scale = nan"]),
    "acceleration limits added": (
        "ur5", lambda a: _set_limits(a, acceleration=[0.1] * 6), [],
        ["exceeds its metadata's acceleration limit"]),
    "joints renamed": ("lab2", lambda a: _set_meta(a, joints=["a", "b"]), [],
                       ["metadata joints = ['a', 'b']", "robot 'lab2''s"]),
    "joints of one": ("lab2", lambda a: _set_meta(a, joints=["joint1"]), [],
                      ["metadata joints = ['joint1']"]),
    "method bogus": ("lab2", lambda a: _set_meta(a, method="rrt"), [],
                     ["metadata method = 'rrt'"]),
    "extra_constraints [5]": ("lab2", lambda a: _set_meta(a, extra_constraints=[5]), [],
                              ["metadata extra_constraints = [5]"]),
    "versions a list": ("lab2", lambda a: _set_meta(a, versions=[1]), [],
                        ["metadata versions = [1]"]),
    # the second audit's: the limits inside the metadata, and what it says of the plan
    "free end edited to rest": ("lab2-free-end", lambda a: _set_limits(a, end_speed=0.0), [],
                                ["metadata limits end_speed = 0.0 1/s, but the profile ends "
                                 "at s' = 3.09"]),
    "free end edited to 100, alg3": ("lab2-free-end", lambda a: _set_limits(a, end_speed=100.0),
                                     ["--algorithm", "alg3"], ["end_speed = 100.0 1/s, but"]),
    "free end 1e308, alg3": ("lab2-free-end", lambda a: _set_limits(a, end_speed=1e308),
                             ["--algorithm", "alg3"], ["end_speed 1e+308: expected a finite "
                                                       "path speed from 0 to 1e+06"]),
    "free end removed": ("lab2-free-end", lambda a: _set_meta(a, limits={
        k: v for k, v in json.loads(str(a["metadata"]))["limits"].items()
        if k != "end_speed"}), [], ["metadata limits lacks end_speed"]),
    "a rest plan marked free": ("lab2", lambda a: _set_limits(a, end_speed="max"), [],
                                ["end_speed = 'max' (a free end), but the profile is at rest"]),
    "relabelled collocation": ("lab2", lambda a: _set_meta(a, method="collocation"), [],
                               ["metadata method = 'collocation': expected the profile's own, "
                                "'phase-plane'"]),
    "grid 3 for the re-planner": ("ur5", lambda a: _set_meta(a, grid=3),
                                  ["--algorithm", "alg3"],
                                  ["metadata grid = 3: the re-planner's", "are not nodes of "
                                   "the plan's own grid"]),
    "a tool speed it does not hold": ("ur5", lambda a: _set_meta(a, extra_constraints=[{
        "kind": "tool speed", "v_max": 0.05, "joint": "wrist_3_joint",
        "offset": [0.0, 0.0, 0.0]}]), [],
        ["exceeds its metadata's tool speed limit 0.05 m/s at wrist_3_joint"]),
    "a tool speed lowered": ("ur5-tool", lambda a: _set_meta(a, extra_constraints=[
        {**json.loads(str(a["metadata"]))["extra_constraints"][0], "v_max": 0.25}]), [],
        ["exceeds its metadata's tool speed limit 0.25 m/s"]),
    "a tool speed of another form": ("ur5", lambda a: _set_meta(a, extra_constraints=[
        {"kind": "tool speed", "speed": 0.5}]), [], ["expected a tool speed's kind, v_max"]),
    "a shipped path's name on other waypoints": ("ur5", lambda a: _set_meta(
        a, path="panda-demo"), [], ["metadata path = 'panda-demo', a shipped path, but its "
                                    "waypoints are not that path's"]),
    "profile grid 10^6": ("lab2", lambda a: a.update(profile_meta=np.array(json.dumps(dict(
        json.loads(str(a["profile_meta"])), grid=10**6)))), [],
        ["profile_meta grid = 1000000", "its MVC's"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_plan_file_is_one_clean_error_and_no_file(case, plans, tmp_path):
    robot, mutation, flags, words = CASES[case]
    file = tmp_path / "plan.npz"
    if isinstance(mutation, bytes):
        file.write_bytes(mutation)
    elif isinstance(mutation, float):
        raw = plans(robot).read_bytes()
        file.write_bytes(raw[:int(mutation * len(raw))])
    else:
        arrays = _arrays(plans(robot))
        mutation(arrays)
        np.savez(file, **arrays)
    out = tmp_path / "out"
    status, err = _cli("export-c", str(file), "--out", str(out), *flags)
    assert status == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "; hint: " in lines[0], err
    assert "internal error" not in err
    for word in words:
        assert word in err, (word, err)
    assert not out.exists()


def test_the_size_is_refused_before_anything_is_generated(plans, tmp_path, monkeypatch):
    """grid 10^6 in the metadata wrote a 325 MB .c (gcc could not compile it in 4 GB): now
    such a grid is refused (above), and an export whose tables would make the file larger
    than the bound (here lowered to 0.1 MB) is refused by the estimate before the step's
    code is built."""
    def never(*_):
        raise AssertionError("code generated for an export that is too large")
    monkeypatch.setattr(step, "online_function", never)
    monkeypatch.setattr(c_file, "EXPORT_MAX_C_BYTES", 100_000)
    status, err = _cli("export-c", str(plans("lab2")), "--out", str(tmp_path / "out"),
                       "--algorithm", "alg3")
    assert status == 2 and "the C file would be about" in err, err
    assert not (tmp_path / "out").exists()


def test_the_estimate_bounds_the_file_and_the_file_is_checked_too(plans, tmp_path,
                                                                  monkeypatch):
    """The estimate is at least the size written, and within 1.5 times it, for the example
    exports; a file that the estimate lets through but that is over the bound is refused
    on its text, and nothing is written."""
    for robot, flags in (("lab2", []), ("lab2", ["--algorithm", "alg3"]), ("ur5", [])):
        out = tmp_path / f"{robot}{len(flags)}"
        assert _cli("export-c", str(plans(robot)), "--out", str(out), *flags)[0] == 0
        cfg = config_from_file(plans(robot), "computed-torque", lambda n: Gains.of(1.0, 1.0, n),
                               SecondaryLoop("alg2"), 0.001)
        grid = None
        if flags:
            cfg, _, replan = adaptive_export(plans(robot), cfg, Adaptation())
            grid = replan[1]
        size = (out / "timescale_online.c").stat().st_size
        assert size <= c_file.estimated_bytes(cfg, grid) <= 1.5 * size, (robot, flags)
    monkeypatch.setattr(c_file, "BYTES_PER_DOUBLE", 1)
    monkeypatch.setattr(c_file, "EXPORT_MAX_C_BYTES", 200_000)
    status, err = _cli("export-c", str(plans("lab2")), "--out", str(tmp_path / "small"))
    assert status == 2 and "the C file is 0.3 MB: expected at most 0 MB" in err, err
    assert not (tmp_path / "small").exists()


def test_a_failed_write_leaves_the_folder_as_it_was(plans, tmp_path, monkeypatch):
    """The header was written before the source: a source that failed to write left a
    header of this export beside an older source.  Now both go to partial files, renamed
    only when both are written."""
    out = tmp_path / "out"
    assert _cli("export-c", str(plans("lab2")), "--out", str(out), "--kp", "81")[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = []
    real = Path.write_bytes

    def full_disk(self, data):
        calls.append(self.name)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(self, data)
    monkeypatch.setattr(Path, "write_bytes", full_disk)
    status, err = _cli("export-c", str(plans("lab2")), "--out", str(out), "--kp", "90")
    assert status == 2 and "No space left on device" in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _plant_step(robot, model, data, q, v, tau, dt, substeps=10):
    """The exact model as the plant: ``M(q) q'' + c + g + D q' = tau`` (Pinocchio's ABA),
    ``tau`` held over ``dt``, integrated by RK4 in ``substeps`` steps."""
    def acc(q_, v_):
        return pin.aba(model, data, robot.to_pinocchio_configuration(q_), v_,
                       tau - robot.damping * v_)
    h = dt / substeps
    for _ in range(substeps):
        k1q, k1v = v, acc(q, v)
        k2q, k2v = v + h / 2 * k1v, acc(q + h / 2 * k1q, v + h / 2 * k1v)
        k3q, k3v = v + h / 2 * k2v, acc(q + h / 2 * k2q, v + h / 2 * k2v)
        k4q, k4v = v + h * k3v, acc(q + h * k3q, v + h * k3v)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, v


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
@pytest.mark.parametrize("robot", list(EXAMPLES))
def test_the_exported_controller_follows_the_plan_to_its_end(robot, plans, tmp_path):
    """Each example plan exported (``export-c``, Algorithm 2, computed torque), compiled,
    and run in closed loop on the exact model (Pinocchio's forward dynamics, independent of
    timescale's): the reference arrives (status 1, and stays there) within 3 % of the
    plan's traversal time, its s(t) within 2 % of the path of the plan's own time law, the
    joints within 1 % of their range of the path at the reference, and they come to rest
    at the path's end; the torques hold their limits wherever the bounds do not conflict.
    The exported profile is also one that the C's own check (ts_set_profile) accepts.
    The panda plan could not be exported at all before (its URDF was loaded with the
    fingers unlocked: 'torque limit has shape (7,), expected one value or 9 values')."""
    dt, gains = 0.001, (["--kp", "81", "--kv", "18"] if robot == "lab2" else
                        ["--kp", "2500", "--kv", "100"])
    out = tmp_path / "out"
    status, err = _cli("export-c", str(plans(robot)), "--out", str(out), "--dt", str(dt),
                       *gains)
    assert status == 0, err
    exe = tmp_path / "driver"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-O2", "-I", str(out), "-o", str(exe),
                    str(DRIVER), str(out / "timescale_online.c"), "-lm"], check=True,
                   capture_output=True)
    traj = NominalTrajectory.load(plans(robot))     # the plan, and its robot and path as
    model_robot = load_robot(robot).with_torque_limits(   # it was planned for
        traj.metadata["robot_torque_limits"]).with_friction(traj.metadata["robot_damping"])
    path = load_path(EXAMPLES[robot])
    # the exported plan's profile is one the C's own check takes (ts_set_profile returns 0)
    swap = tmp_path / "driver_swap"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-O2", "-DTS_PROFILE_SWAP", "-I", str(out),
                    "-o", str(swap), str(DRIVER), str(out / "timescale_online.c"), "-lm"],
                   check=True, capture_output=True)
    prof = traj.profile
    text = f"0 {prof.cells} " + " ".join(repr(float(v)) for v in [*prof.s, *prof.xa, *prof.xb,
                                                                *prof.da, *prof.db])
    start = " ".join(repr(float(v)) for v in [*path(path.s0)[0], *np.zeros(model_robot.n), dt])
    lines = subprocess.run([str(swap)], input=f"{text}\n{start}\n", capture_output=True,
                           text=True, check=True).stdout.splitlines()
    assert lines[1] == "set 0", lines[:3]
    n, T = model_robot.n, traj.duration
    model = model_robot.pinocchio_model
    data = model.createData()
    q, v = np.array(path(path.s0)[0], float), np.zeros(n)
    proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, bufsize=1)
    try:
        s_prev = float(proc.stdout.readline().split()[0])
        rows = []
        for _ in range(int((1.1 * T + 1.0) / dt)):   # and 1 s to come to rest
            proc.stdin.write(" ".join(repr(float(x)) for x in (*q, *v, dt)) + "\n")
            proc.stdin.flush()
            r = [float(x) for x in proc.stdout.readline().split()]
            rows.append((s_prev, *q, *v, *r))   # the reference the sample was taken against
            s_prev = r[1]
            q, v = _plant_step(model_robot, model, data, q, v, np.array(r[5:5 + n]), dt)
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)
    rows = np.array(rows)
    s_ref, q_meas = rows[:, 0], rows[:, 1:1 + n]
    status, s_next = rows[:, 1 + 2 * n], rows[:, 2 + 2 * n]
    assert set(np.unique(status)) <= {0, 1, 2}
    arrived = np.flatnonzero(status == 1)
    assert arrived.size and np.all(status[arrived[0]:] == 1)
    t_arrive = arrived[0] * dt           # status 1 at the sample after the reference's end
    assert abs(t_arrive - T) <= 0.03 * T, (t_arrive, T)
    t = dt * np.arange(1, rows.shape[0] + 1)
    s_plan = traj.profile.s_at(np.minimum(t, T))
    assert np.abs(s_next - s_plan).max() <= 0.02 * (path.sf - path.s0)
    grid = np.linspace(path.s0, path.sf, 2001)
    span = np.ptp(path(grid)[0], axis=0)
    error = np.abs(q_meas - path(s_ref)[0]) / np.maximum(span, 1e-9)
    assert error.max() <= 0.01, error.max()
    assert np.abs(q - path(path.sf)[0]).max() <= 1e-4 * span.max()
    assert np.abs(v).max() <= 1e-3
    # the torques hold the limits but where the bounds conflict (status 2), which happens
    # only about the plan's singular points (zero inertia): within 2 % of the path's length
    tau = rows[:, 6 + 2 * n:6 + 3 * n]
    ratio = (np.abs(tau) / model_robot.torque_limits).max(axis=1)
    assert ratio[status != 2].max() <= 1 + 1e-9
    singular = np.array([p.s for p in traj.profile.switch_points if p.kind == "singular"])
    conflict = s_ref[status == 2]
    if conflict.size:
        far = np.abs(conflict[:, None] - singular[None, :]).min(axis=1)
        assert far.max() <= 0.02 * (path.sf - path.s0)


URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="{m2}"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="0" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="0" velocity="2"/></joint>
</robot>
"""


def test_a_urdf_plan_exports_with_its_limits_and_not_once_its_urdf_changed(tmp_path):
    """A URDF without effort limits, planned with limits given (``load_robot(...,
    torque_limits=...)``), exports: its URDF is loaded with the plan's limits.  Once a mass
    in the URDF is changed, the joint table's torques (Pinocchio's RNEA of the URDF as it
    now is) no longer match, and the export is refused."""
    from timescale import plan, spline_path

    urdf = tmp_path / "two.urdf"
    urdf.write_text(URDF.format(m2=1.0))
    robot = load_robot(str(urdf), torque_limits=[10.0, 8.0])
    path = spline_path([[0.0, 0.0], [0.5, 0.3], [1.0, -0.2]], name="two-line")
    file = tmp_path / "plan.npz"
    plan(robot, path, grid=100).trajectory.save(file)
    status, err = _cli("export-c", str(file), "--out", str(tmp_path / "out"))
    assert status == 0, err                                # was: no torque limits in the URDF
    urdf.write_text(URDF.format(m2=1.2))
    status, err = _cli("export-c", str(file), "--out", str(tmp_path / "out2"))
    assert status == 2 and "joint table's tau differs" in err, err
    assert not (tmp_path / "out2").exists()


def test_a_csv_trajectory_is_not_a_plan_to_export(tmp_path):
    """``plan --out F.csv`` writes samples in time, not the profile: export-c read it as a
    trajectory without a profile and failed on None (exit 1)."""
    file = tmp_path / "plan.csv"
    assert _cli("plan", "--robot", "lab2", "--path", "paper-ellipse", "--grid", "100",
                "--out", str(file))[0] == 0
    status, err = _cli("export-c", str(file), "--out", str(tmp_path / "out"))
    assert status == 2 and "expected the .npz plan" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("variant,flags", [("lab2-free-end", []),
                                           ("lab2-free-end", ["--algorithm", "alg3"]),
                                           ("ur5-tool", [])])
def test_plans_with_other_limits_export(variant, flags, plans, tmp_path):
    """A free end and a tool speed, as plan() wrote them, pass every check above; a plan
    that arrives moving says so (at the end the step brakes the robot beyond the limits:
    11x on lab2's free end, the second audit)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status, err = _cli("export-c", str(plans(variant)), "--out", str(tmp_path / "out"),
                           *flags)
    assert status == 0 and (tmp_path / "out" / "timescale_online.c").is_file(), err
    moving = [w for w in caught if "the plan arrives with the joints moving" in str(w.message)]
    assert len(moving) == ("free-end" in variant), [str(w.message) for w in caught]
