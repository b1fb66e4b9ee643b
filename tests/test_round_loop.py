"""The phase-plane planner's certification round loop (issue 22 item 0): the plan at any
grid is the optimum (refining where backing off would cost time), never stands still
inside the path, and says when a finer grid would be faster.

References are independent of the planner: the Rockit two-link example's optimum
(0.833728 s, from its own collocation, the outside audit's reachability reference),
toppra's time extrapolated in N, the planner at grid 8000 (a finer grid of the same
method: its time converges from above), and Pinocchio on the exported motion.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from timescale import load_robot, spline_path
from timescale.path.paths import JointPath
from timescale.planning.constraints import Limits
from timescale.planning.planner import plan
from timescale.robot.model import JointLimits, Robot

#: Rockit's two-link example (examples/..._pathfollowing: l = 1/1 m, m = 1/2 kg, centres of
#: mass at 0.5 m, I = 0.5 kg m^2 about them, torque limits 30/15 N m, gravity along -y)
ROCKIT_T_FREE_END = 0.833728


def rockit_arm() -> Robot:
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -9.81, 0.0]), np.zeros(3))
    parent = 0
    for i, (offset, mass) in enumerate([(0.0, 1.0), (1.0, 2.0)]):
        jid = model.addJoint(parent, pin.JointModelRZ(),
                             pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0])), f"joint{i + 1}")
        model.appendBodyToJoint(jid, pin.Inertia(mass, np.array([0.5, 0.0, 0.0]),
                                                 np.diag([0.0, 0.0, 0.5])), pin.SE3.Identity())
        parent = jid
    limits = JointLimits(np.full(2, -np.inf), np.full(2, np.inf), np.full(2, np.inf),
                         np.array([30.0, 15.0]))
    return Robot("rockit2", model, limits, np.zeros(2))


def rockit_line() -> JointPath:
    """The tool on a straight line from (0, 1.5) to (1.5, 0), by the arm's analytic IK
    (elbow angle from the law of cosines, Rockit's ``chi_inv``)."""
    def expression(s):
        y0, y1 = 1.5 * s, 1.5 * (1 - s)
        c = (y0 ** 2 + y1 ** 2 - 2.0) / 2.0
        q2 = ca.acos(c)
        return ca.vertcat(ca.atan2(y1, y0) - ca.atan2(ca.sin(q2), 1 + c), q2)
    return JointPath("rockit-line", expression, 0.0, 1.0)


@pytest.fixture(scope="module")
def rockit():
    return rockit_arm(), rockit_line()


def test_the_rockit_line_with_a_free_end_plans_at_every_grid(rockit):
    """Starting at 1 m/s of the tool, arriving on the limit curve (``end_speed="max"``):
    refused at grid >= 3000 before (a forward arc into the end on the MVC, in the last
    graded cell, taken for a slide along the torque MVC: 122 % over)."""
    robot, path = rockit
    start = 1.0 / np.hypot(1.5, 1.5)   # 1 m/s along |d y / d s| = 1.5 sqrt(2) m
    for grid in range(1000, 8001, 1000):
        p = plan(robot, path, Limits(velocity=False, start_speed=start, end_speed="max"),
                 grid=grid, check="pinocchio" if grid == 8000 else "compiled")
        assert abs(p.traversal_time - ROCKIT_T_FREE_END) < 1e-6, grid
        assert p.check.max_ratio <= 1 + 1e-6
        assert not p.warnings


def test_the_rockit_line_at_rest_matches_toppra_at_every_grid(rockit):
    """Rest to rest (Rockit gives no number for it): toppra's time extrapolated in N
    (2 T(2N) - T(N), N = 2000; its own convergence is 1/N from above, 2.5e-6 left)."""
    solve_toppra = pytest.importorskip("toppra_reference").solve_toppra
    robot, path = rockit
    limits = Limits(velocity=False)
    ref = 2 * solve_toppra(robot, path, limits, grid=4000).traversal_time \
        - solve_toppra(robot, path, limits, grid=2000).traversal_time
    for grid in range(1000, 8001, 1000):
        t = plan(robot, path, limits, grid=grid).traversal_time
        assert abs(t / ref - 1) < 1e-5, grid


# -- damped xarm7 paths (tests/data/round_loop_xarm7.json) ------------------------------
CASES = json.loads((Path(__file__).parent / "data" / "round_loop_xarm7.json").read_text())["cases"]


@pytest.fixture(scope="module")
def xarm7():
    return load_robot("xarm7")


def _plan(robot, key, grid=None, **kw):
    case = CASES[key]
    return plan(robot, spline_path(np.array(case["waypoints"])),
                Limits(torque_scale=case["torque_scale"]), grid=grid, **kw)


@pytest.mark.parametrize("key", ["8:19", "10:0", "11:35"])
def test_the_default_grid_is_within_1e_4_of_grid_8000_on_damped_paths(xarm7, key):
    """Gravity near the torque limit (scales 0.62-0.66): a back-off of 2e-4 of the limit
    takes a large part of the room gravity leaves, and cost up to 12.5 % of T (8:19:
    58.02 s at grid 1000, 51.43 s at grid 8000); such cells are refined now."""
    fine = _plan(xarm7, key, grid=8000)
    p = _plan(xarm7, key, check="pinocchio")
    assert p.traversal_time <= fine.traversal_time * (1 + 1e-4)
    assert p.traversal_time >= fine.traversal_time * (1 - 1e-5)   # never under the optimum
    assert p.check.max_ratio <= 1 + 1e-6


@pytest.mark.parametrize("key,slower", [("8:19", False), ("1:14", False), ("6:8", True)])
def test_plan_warns_when_a_finer_grid_is_faster_and_only_then(xarm7, key, slower):
    """The warning is keyed on an estimate of the gain of a finer grid, not on the cost
    over the first sweeps (8:19: 3.6e-2, 1:14: 1.1e-4, yet both within 6.1e-5 of grid
    8000): checked against the plan at grid 8000 itself."""
    p, fine = _plan(xarm7, key), _plan(xarm7, key, grid=8000)
    gap = p.traversal_time / fine.traversal_time - 1
    warned = any("finer grid gives" in w for w in p.warnings)
    assert (gap > 1e-4) == slower
    assert warned == slower
    if not slower:
        assert p.profile.info["backoff"]["relative_time_cost"] > 1e-4   # the false alarm


@pytest.mark.xfail(strict=True, reason="a cell across a corner of the MVC (or a crossing "
                   "into it with stiff bounds) overshoots by the same ratio at any width: "
                   "refining does not shrink it; a node at the corner would (not done)")
def test_a_path_with_a_persistent_overshoot_plans(xarm7):
    """9:18 is refused (NotAdmissibleError, 15.5 % over torque joint2 at s = 0.789) though
    gravity fits the limits everywhere (at torque scale 0.58 it does not)."""
    _plan(xarm7, "9:18")
