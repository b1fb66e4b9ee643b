"""Constraints as objects: a tool's Cartesian speed, and a constraint written in a test.

Checked like the joint limits, from the outside: the exported CSV's ``q`` column,
Pinocchio's forward kinematics of the tool point at every row, numerically
differentiated, against the speed limit.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from timescale import TimescaleError, load_path, load_robot
from timescale.app.cli import main
from timescale.planning.constraint_kinds import Constraint, Motion, RowBlock, ToolSpeed
from timescale.planning.planner import plan

DT = 1e-4


def _tool_speed_from_csv(file, robot, joint, offset):
    """|d p / dt| of the tool point from the CSV's q column alone (central differences)."""
    data = np.loadtxt(file, delimiter=",", skiprows=1)
    t, q = data[:-1, 0], data[:-1, 4:4 + robot.n]      # the last row is off the dt grid
    model = robot.pinocchio_model
    pin_data = model.createData()
    jid = model.getJointId(joint)
    qp = robot.to_pinocchio_configuration(q)
    p = np.empty((t.size, 3))
    for k in range(t.size):
        pin.forwardKinematics(model, pin_data, qp[k])
        oMi = pin_data.oMi[jid]
        p[k] = oMi.rotation @ offset + oMi.translation
    return np.linalg.norm((p[2:] - p[:-2]) / (2 * DT), axis=1)


@pytest.mark.parametrize("v_max,offset", [(0.5, [0.0, 0.0, 0.0]), (0.8, [0.0, 0.1, 0.05])])
def test_tool_speed_holds_on_the_exported_motion(v_max, offset, tmp_path):
    robot = load_robot("ur5")
    out = tmp_path / "plan.csv"
    assert main(["plan", "--robot", "ur5", "--path", "ur5-demo", "--tool-speed", str(v_max),
                 "--tool-offset", ",".join(map(str, offset)), "--out", str(out), "--dt",
                 str(DT), "--json", str(tmp_path / "r.json")]) == 0
    speed = _tool_speed_from_csv(out, robot, robot.joint_names[-1], np.array(offset))
    # central differences of a smooth point path: dt^2 |p'''| / 6, about 1e-8 m/s here
    assert speed.max() <= v_max * (1 + 1e-6)
    assert speed.max() >= v_max * (1 - 1e-4)            # it binds: the plan rides the limit
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["warnings"] == []
    assert list(report["other_ratios"].values())[0] == pytest.approx(1.0, abs=1e-6)
    assert report["extra_constraints"][0]["v_max"] == v_max


def test_tool_speed_makes_the_plan_slower_never_faster():
    robot, path = load_robot("ur5"), load_path("ur5-demo")
    free = plan(robot, path).traversal_time
    times = [plan(robot, path, extra_constraints=[ToolSpeed(robot, v)]).traversal_time
             for v in (2.0, 1.0, 0.5)]
    assert free <= times[0] <= times[1] <= times[2]
    # cruising at the tool limit dominates: halving it roughly doubles the time
    assert 1.8 < times[2] / times[1] < 2.05


class TorqueSum(Constraint):
    """|tau_1 + tau_2| <= limit: a row the planner has never seen, written here."""

    kind = "torque sum"
    labels = ("torque sum of joints 1 and 2",)

    def __init__(self, limit):
        self.limit = float(limit)

    def rows(self, p):
        def col(a):
            return (a[:, 0] + a[:, 1])[:, None]

        return RowBlock(col(p.a1), col(p.a2), col(p.a3), col(p.a4), np.array([-self.limit]),
                        np.array([self.limit]), self.labels)

    def check(self, robot, motion: Motion):
        return np.abs(motion.tau[:, 0] + motion.tau[:, 1])[:, None] / self.limit


def test_a_constraint_of_ones_own_needs_no_planner_change():
    robot, path = load_robot("planar2"), load_path("paper-ellipse")
    base = plan(robot, path)
    result = plan(robot, path, extra_constraints=[TorqueSum(20.0)], check="pinocchio")
    ratio = result.check.others["torque sum of joints 1 and 2"]
    assert ratio == pytest.approx(1.0, abs=1e-6)           # it binds, and holds
    assert result.check.max_ratio <= 1 + 1e-6
    assert result.traversal_time > base.traversal_time
    tau = result.trajectory.sample(np.linspace(0, result.traversal_time, 2001)).tau
    assert np.abs(tau[:, 0] + tau[:, 1]).max() <= 20.0 * (1 + 1e-6)


def test_bad_tool_speed():
    robot = load_robot("ur5")
    with pytest.raises(TimescaleError, match=r"tool speed -1: expected a speed > 0"):
        ToolSpeed(robot, -1)
    with pytest.raises(TimescaleError, match=r"tool joint 'hand': expected one of"):
        ToolSpeed(robot, 1.0, joint="hand")
    with pytest.raises(TimescaleError, match=r"tool offset \[1.0\]: expected 3 numbers"):
        ToolSpeed(robot, 1.0, offset=[1.0])
    with pytest.raises(TimescaleError, match=r"expected a timescale constraint_kinds"):
        plan(robot, load_path("ur5-demo"), extra_constraints=["fast"])
