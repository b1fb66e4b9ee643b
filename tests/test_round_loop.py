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
from timescale.errors import NotAdmissibleError
from timescale.path.paths import JointPath
from timescale.planning.constraints import Limits
from timescale.planning.phase_plane import standstill
from timescale.planning.planner import plan
from timescale.planning.profile import PathProfile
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


@pytest.mark.parametrize("key", ["8:19", "10:0", "11:35", "6:8", "5:37", "3:55", "9:18"])
def test_the_default_grid_is_within_1e_4_of_grid_8000_on_damped_paths(xarm7, key):
    """Gravity near the torque limit (scales 0.62-0.66): a back-off of 2e-4 of the limit
    takes a large part of the room gravity leaves, and cost up to 12.5 % of T (8:19:
    58.02 s at grid 1000, 51.43 s at grid 8000); such cells are refined now.  6:8, 3:55:
    a slide along the speed limit curve across a corner (two joints' curves cross; before:
    backed off by 0.57 and 0.37, 0.5 % and 0.15 % slow); 5:37, 9:18: a forward arc into a
    corner of the torque MVC at a zero-inertia point (before: 1 % slow, and refused)."""
    fine = _plan(xarm7, key, grid=8000)
    p = _plan(xarm7, key, check="pinocchio")
    assert p.traversal_time <= fine.traversal_time * (1 + 1e-4)
    assert p.traversal_time >= fine.traversal_time * (1 - 1e-5)   # never under the optimum
    assert p.check.max_ratio <= 1 + 1e-6
    assert p.profile.info["backoff"]["max_margin"] < 0.01


@pytest.mark.parametrize("key,grid,slower", [("8:19", 1000, False), ("1:14", 1000, False),
                                             ("10:0", 250, True), ("8:19", 250, True)])
def test_plan_warns_when_a_finer_grid_is_faster_and_only_then(xarm7, key, grid, slower):
    """The warning is keyed on an estimate of the gain of a finer grid, not on the cost
    over the first sweeps (8:19: 3.9e-2, yet within 1e-6 of grid 8000): checked against
    the plan at grid 8000 itself.  (A coarse grid of 250 cells runs out of cells to
    refine: 3.5e-3 and 3.4e-4 slower.)"""
    p, fine = _plan(xarm7, key, grid=grid), _plan(xarm7, key, grid=8000)
    gap = p.traversal_time / fine.traversal_time - 1
    warned = any("finer grid gives" in w for w in p.warnings)
    assert (gap > 1e-4) == slower
    assert warned == slower
    if key == "8:19" and not slower:
        assert p.profile.info["backoff"]["relative_time_cost"] > 1e-4   # the false alarm


def test_a_slide_across_a_corner_of_the_speed_limit_curve_has_a_node_there(xarm7):
    """3:55: where the joint that sets the speed limit curve changes, the curve has a
    kink; the plan has a node there and the two cells beside it follow their own joint's
    curve (Pinocchio on the exported motion holds every joint velocity to 1 + 1e-9 and the
    torques to 1 + 1e-6, with no back-off to speak of)."""
    p = _plan(xarm7, "3:55", check="pinocchio")
    rows = p.constraints.rows(p.profile.s)
    j = rows.velocity_binding
    change = np.flatnonzero(j[:-1] != j[1:])
    assert change.size
    xv = rows.x_velocity_joints
    # at every change, one of the two nodes has both joints' curves equal (a corner node)
    for k in change:
        a, b = j[k], j[k + 1]
        gaps = [abs(xv[i, a] / xv[i, b] - 1) for i in (k, k + 1)]
        assert min(gaps) < 1e-8, (k, gaps)
    assert p.check.max_ratio <= 1 + 1e-6
    assert p.profile.info["backoff"]["max_margin"] < 1e-3


# -- never standing still inside the path -------------------------------------------------
def _hand_made(xs, slopes):
    """A profile through ``xs`` at s = 0, 1/n, ..., 1 with node slopes ``slopes``."""
    xs, slopes = np.asarray(xs, float), np.asarray(slopes, float)
    s = np.linspace(0.0, 1.0, xs.size)
    return PathProfile(s, xs[:-1], xs[1:], slopes[:-1], slopes[1:], method="hand-made",
                       grid=xs.size - 1)


def test_standstill_finds_a_cell_that_dips_to_rest_between_its_nodes():
    """Every inner node at s'^2 = 1, but the middle cell's cubic touches zero between them
    (the robot stops there).  Starting and stopping at rest are not standing
    still."""
    moving = _hand_made([0.0, 1.0, 1.0, 0.0], [3.0, 0.0, 0.0, -3.0])
    assert standstill(moving) is None
    # the middle cell, width 1/3: a cubic from 1 to 1 with end slopes -12, +12 has its
    # minimum 1 - 12 (1/3) / 4 = 0 at its middle
    dipping = _hand_made([0.0, 1.0, 1.0, 0.0], [3.0, -12.0, 12.0, -3.0])
    assert abs(dipping.evaluate(np.array([1]), np.array([0.5]))[0][0]) < 1e-12
    a, b = standstill(dipping)
    assert (a, b) == pytest.approx((1 / 3, 2 / 3))


def test_plan_never_hands_out_a_profile_at_rest(xarm7, monkeypatch):
    """Where the round loop's profile stands still inside the path (here: reported so by a
    stand-in for the detector, for the first plan only), plan() re-plans on a doubled
    grid; where it still does, it refuses with the stretch (exit 3), never a profile with
    an unbounded time."""
    import timescale.planning.phase_plane as pp
    calls = []
    real = pp.standstill

    def once(profile):
        calls.append(profile.grid)
        return (0.1, 0.2) if len(calls) == 1 else real(profile)

    grids = []
    planner = pp.plan_phase_plane

    def recorded(constraints, grid=1000, *rest):
        grids.append(grid)
        return planner(constraints, grid, *rest)

    monkeypatch.setattr(pp, "standstill", once)
    monkeypatch.setattr(pp, "plan_phase_plane", recorded)   # the re-plan calls it by name
    p = _plan(xarm7, "1:14")
    assert len(calls) == 2 and grids[-1] == 2000            # re-planned on a doubled grid
    monkeypatch.setattr(pp, "plan_phase_plane", planner)
    assert np.isfinite(p.traversal_time) and p.traversal_time < 1e3
    monkeypatch.setattr(pp, "standstill", lambda profile: (0.1, 0.2))
    with pytest.raises(NotAdmissibleError, match=r"comes to rest.*\[0.1, 0.2\]") as err:
        _plan(xarm7, "1:14")
    assert err.value.exit_code == 3


def test_a_stretch_where_gravity_uses_nearly_all_of_a_limit_is_crossed():
    """The planar two-link arm held against gravity at 99.9 % of the shoulder's limit over
    a stretch (the crawl where a back-off or a coarse cell could bring the profile to
    rest): the plan moves through it (finite time, no stretch at rest, Pinocchio within
    1 + 1e-6)."""
    robot = load_robot("planar2")
    # shoulder gravity at the horizontal arm, elbow straight: the limit 1.001 x that
    q = np.array([[-0.3, 0.0], [0.0, 0.0], [0.02, 0.0], [0.3, 0.4]])
    path = spline_path(q)
    import pinocchio as pin
    data = robot.pinocchio_model.createData()
    g = max(abs(pin.computeGeneralizedGravity(robot.pinocchio_model, data,
                                              robot.to_pinocchio_configuration(
                                                  path(np.array([s]))[0])[0])[0])
            for s in np.linspace(0, 1, 201))
    scale = 1.001 * g / robot.torque_limits[0]
    p = plan(robot, path, Limits(torque_scale=scale, velocity=False), check="pinocchio")
    from timescale.planning.phase_plane import standstill as find
    assert find(p.profile) is None
    assert np.isfinite(p.traversal_time) and p.traversal_time < 1e3
    assert p.check.max_ratio <= 1 + 1e-6
