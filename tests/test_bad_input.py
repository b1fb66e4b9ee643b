"""Every bad input raises one exception type of ours, with a message naming the bad value."""

from __future__ import annotations

import numpy as np
import pytest

from timescale import (
    PathError,
    RobotModelError,
    TimescaleError,
    load_path,
    load_robot,
    project,
    spline_path,
)

URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="{m1}"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="{m2}"/>
    <inertia ixx="{i2}" iyy="{i2}" izz="{i2}" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="{e1}" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="5" velocity="2"/></joint>
</robot>
"""


def _urdf(tmp_path, m1=1.0, m2=1.0, i2=0.01, e1=10.0):
    file = tmp_path / "two.urdf"
    file.write_text(URDF.format(m1=m1, m2=m2, i2=i2, e1=e1))
    return file


def test_valid_urdf_file_loads(tmp_path):
    robot = load_robot(str(_urdf(tmp_path)))
    assert robot.n == 2 and robot.torque_limits.tolist() == [10.0, 5.0]


def test_unknown_robot_lists_close_matches():
    with pytest.raises(RobotModelError, match=r"unknown robot 'pandaa'.*did you mean 'panda'"):
        load_robot("pandaa")


def test_missing_urdf(tmp_path):
    with pytest.raises(RobotModelError, match=r"URDF file '.*nothere.urdf' does not exist"):
        load_robot(str(tmp_path / "nothere.urdf"))


def test_unparsable_urdf(tmp_path):
    file = tmp_path / "bad.urdf"
    file.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(RobotModelError, match=r"bad.urdf' could not be parsed"):
        load_robot(str(file))


def test_zero_effort_needs_an_override(tmp_path):
    file = _urdf(tmp_path, e1=0.0)
    with pytest.raises(RobotModelError, match=r"no positive effort limit for joint\(s\) j1 \(0\)"):
        load_robot(str(file))
    assert load_robot(str(file), torque_limits={"j1": 7.0}).torque_limits.tolist() == [7.0, 5.0]


def test_negative_mass(tmp_path):
    with pytest.raises(RobotModelError, match=r"joint 'j2' has mass -1"):
        load_robot(str(_urdf(tmp_path, m2=-1.0)))


def test_massless_joint(tmp_path):
    with pytest.raises(RobotModelError, match=r"mass matrix is singular.*joint 'j2'"):
        load_robot(str(_urdf(tmp_path, m2=0.0, i2=0.0)))


def test_bad_overrides():
    with pytest.raises(RobotModelError, match=r"unknown joint 'elbowx'"):
        load_robot("planar2", torque_limits={"elbowx": 3.0})
    with pytest.raises(RobotModelError, match=r"torque limit has shape \(3,\), expected"):
        load_robot("ur5", torque_limits=[1.0, 2.0, 3.0])
    with pytest.raises(RobotModelError, match=r"joint 'joint1' has torque limit -1"):
        load_robot("lab2", torque_limits=[-1.0, 1.0])
    with pytest.raises(RobotModelError, match=r"payload mass must be a positive number, got -2"):
        load_robot("ur5").with_payload(-2.0)
    with pytest.raises(RobotModelError, match=r"cannot lock unknown joint 'finger'"):
        load_robot("panda", locked={"finger": 0.0})


def test_path_wrong_number_of_columns():
    with pytest.raises(PathError, match=r"has 6 coordinates but robot 'panda' has 7 joints"):
        project(load_robot("panda"), load_path("ur5-demo"))


def test_waypoints_nan(tmp_path):
    file = tmp_path / "nan.csv"
    file.write_text("0,0\n1,nan\n2,2\n")
    with pytest.raises(PathError, match=r"waypoint 2, joint 2 is nan"):
        load_path(str(file))


def test_waypoints_inf():
    with pytest.raises(PathError, match=r"waypoint 1, joint 1 is inf"):
        spline_path([[np.inf, 0.0], [1.0, 1.0]])


def test_too_few_waypoints():
    with pytest.raises(PathError, match=r"1 waypoint\(s\), expected at least 2"):
        spline_path([[0.0, 1.0]])


def test_duplicate_consecutive_waypoints():
    with pytest.raises(PathError, match=r"waypoints 2 and 3 are the same point \[1.0, 1.0\]"):
        spline_path([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]])


def test_ragged_csv(tmp_path):
    file = tmp_path / "ragged.csv"
    file.write_text("0,0\n1,1,1\n")
    with pytest.raises(PathError, match=r"line 2 has 3 columns, line 1 has 2"):
        load_path(str(file))


def test_non_numeric_csv(tmp_path):
    file = tmp_path / "text.csv"
    file.write_text("a,b\n0,0\n1,x\n")
    with pytest.raises(PathError, match=r"line 3 \['1', 'x'\] is not numeric: 'x' is not a"):
        load_path(str(file))


def test_typo_in_the_first_waypoint_is_not_a_header(tmp_path):
    """A first row with numbers and a typo is an error, not a header silently dropped."""
    file = tmp_path / "typo.csv"
    file.write_text("# joint 1, joint 2\n0.1,0.2x\n1,1\n2,0\n")
    with pytest.raises(PathError, match=r"line 2 \['0.1', '0.2x'\] mixes numbers and text "
                                        r"\(a header holds column names only\): '0.2x'"):
        load_path(str(file))
    file.write_text("q1,q2\n0.1,0.2\n1,1\n2,0\n")  # a real header: names only
    assert load_path(str(file)).waypoints.shape == (3, 2)


def test_waypoint_outside_joint_limits():
    wp = np.loadtxt(str(_shipped("panda-demo")), delimiter=",", comments="#", skiprows=2)
    wp[2, 3] = 0.5  # panda_joint4 must stay in [-3.0718, -0.0698]
    with pytest.raises(PathError, match=r"waypoint 3 has joint 'panda_joint4' = 0.5, outside"):
        project(load_robot("panda"), spline_path(wp, name="bad"))


def test_spline_overshooting_limits():
    # panda_joint4 waypoints -1, -0.1, -0.1 lie inside [-3.0718, -0.0698]; the spline
    # arrives at the second one rising and overshoots to about 0 before the third
    wp = np.zeros((3, 7)) + [0, 0, 0, -1.0, 0, 1.0, 0]
    wp[1, 3] = wp[2, 3] = -0.1
    wp[1, 0], wp[2, 0] = 1.0, 2.0
    with pytest.raises(PathError, match=r"leaves the position limits of joint 'panda_joint4'"):
        project(load_robot("panda"), spline_path(wp, parameterization="uniform"))


def test_zero_length_path():
    from timescale import Path

    with pytest.raises(PathError, match=r"zero length"):
        Path("still", lambda s: 0 * s + np.array([1.0, 2.0]), 0.0, 1.0)


def test_unknown_path():
    with pytest.raises(PathError, match=r"unknown path 'ellipse'.*paper-ellipse"):
        load_path("ellipse")


def test_all_errors_share_one_base():
    assert issubclass(RobotModelError, TimescaleError)
    assert issubclass(PathError, TimescaleError) and issubclass(TimescaleError, ValueError)


def _shipped(name):
    from timescale.data import models_dir

    return models_dir() / "paths" / f"{name}.csv"
