"""The phase-plane planner against direct collocation, closed forms and metamorphic relations.

Collocation (piecewise-constant s'' per cell, constraints at both cell ends)
converges to the minimum time from above as O(1/N); its Richardson
extrapolation 2 T(2N) - T(N) is compared with the phase-plane time.
"""

from __future__ import annotations

import numpy as np
import pytest

from timescale import load_path, load_robot, project
from timescale.errors import TimescaleError
from timescale.path.paths import Path
from timescale.planning.collocation import cross_check, plan_collocation
from timescale.planning.constraints import Limits, PathConstraints
from timescale.planning.phase_plane import InfeasiblePathError, plan_phase_plane
from timescale.planning.planner import plan
from timescale.planning.recheck import dense_check

DENSE = 1 + 1e-6  # the phase-plane result must hold every limit to this, between nodes too


def _extrapolated_collocation(constraints, warm, n=(200, 400)):
    t1 = plan_collocation(constraints, n[0], warm_start=warm).traversal_time
    t2 = plan_collocation(constraints, n[1], warm_start=warm).traversal_time
    return t2, 2 * t2 - t1


CASES = {
    "lab2": ("lab2", {}, "paper-ellipse", Limits()),
    "planar2": ("planar2", {}, "paper-ellipse", Limits()),
    "ur5 friction": ("ur5", {"damping": 2.0}, "ur5-demo", Limits(acceleration=[12] * 6)),
    "panda": ("panda", {}, "panda-demo", Limits(acceleration=[10] * 7)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_phase_plane_agrees_with_collocation(case):
    name, options, path_name, limits = CASES[case]
    robot = load_robot(name, **options)
    assert robot.damping.max() > 0  # viscous friction is part of every one of these cases
    constraints = PathConstraints(project(robot, load_path(path_name)), limits)
    pp = plan_phase_plane(constraints, 1000)
    fine, extrapolated = _extrapolated_collocation(constraints, pp)
    # the target: within 0.05 % of the optimum that collocation converges to
    assert abs(extrapolated - pp.traversal_time) / pp.traversal_time < 5e-4
    assert fine >= pp.traversal_time * (1 - 1e-6)  # collocation is conservative here
    check = dense_check(constraints, pp)
    assert check.max_ratio <= DENSE, check
    assert check.points >= 10 * pp.grid


def test_lab2_switch_points_closed_form():
    """At s = pi/2 and 3 pi/2, f2' = 0: joint 2's bound is -0.04 s'^2 >= -0.2, s' = sqrt(5)."""
    result = plan(load_robot("lab2"), load_path("paper-ellipse"), check="pinocchio")
    singular = [p for p in result.profile.switch_points if p.kind == "singular"]
    np.testing.assert_allclose([p.s for p in singular], [np.pi / 2, 3 * np.pi / 2], atol=1e-12)
    # the admissible profile stays at or under the static limit s'^2 <= 5 there; backing
    # off the cubic cells next to the singular point costs at most 3e-5 of that speed
    for p in singular:
        assert np.sqrt(5) * (1 - 3e-5) <= p.sdot <= np.sqrt(5) * (1 + 1e-12)
    np.testing.assert_allclose(result.profile.info["zero_inertia_points"],
                               np.arange(5) * np.pi / 2, atol=1e-12)
    assert result.check.max_torque_ratio <= DENSE


def _line(robot, length=0.4):
    return Path("line", lambda s: np.array([length, 0.0]) * s, 0.0, 1.0)


def test_double_integrator_bang_bang():
    """lab2 without friction along q1 = 0.4 s: T = 2 sqrt(L / a_max), a_max = 0.2 / 0.05."""
    robot = load_robot("lab2", damping=0.0)
    result = plan(robot, _line(robot), grid=400, check="pinocchio")
    # 1e-8: the time-law quadrature (5 Gauss points per half cell)
    assert result.traversal_time == pytest.approx(2 * np.sqrt(0.4 / 4.0), rel=1e-8)


def test_damped_double_integrator_closed_form():
    """m q'' + d q' = tau, bang-bang +-tau_max from rest to rest over L, in closed form."""
    m, d, F, L = 0.05, 0.0048, 0.2, 0.4
    robot = load_robot("lab2")
    result = plan(robot, _line(robot, L), grid=1000, check="pinocchio")
    k = d / m

    def pos(t, v0, force):  # solution of m q'' + d q' = force from q=0, q'=v0
        vinf = force / d
        return vinf * t + (v0 - vinf) * (1 - np.exp(-k * t)) / k

    def vel(t, v0, force):
        vinf = force / d
        return vinf + (v0 - vinf) * np.exp(-k * t)

    # accelerate for t1, then brake (force -F) until rest after t2; bisection on t1
    lo, hi = 0.0, 5.0
    for _ in range(200):
        t1 = 0.5 * (lo + hi)
        v1 = vel(t1, 0.0, F)
        t2 = np.log(1 + v1 * d / F) / k  # time to rest under -F
        dist = pos(t1, 0.0, F) + pos(t2, v1, -F)
        lo, hi = (t1, hi) if dist < L else (lo, t1)
    # the plan is admissible, so never faster than the optimum (to the 1e-9 of the time
    # law's quadrature); backing off its cubic cells near rest, where friction makes
    # x(s) ~ a s - b s^(3/2) (no cubic), costs it at most 2e-6
    assert t1 + t2 <= result.traversal_time * (1 + 1e-9)
    assert result.traversal_time <= (t1 + t2) * (1 + 2e-6)


def test_only_the_velocity_limit_binds():
    """Start and end at the velocity limit of joint 1: s' = v / 0.4 all along, T = 0.4 / v."""
    v = 0.5
    robot = load_robot("lab2", velocity_limits=[v, 10.0])
    speed = v / 0.4
    limits = Limits(start_speed=speed, end_speed=speed)
    result = plan(robot, _line(robot), limits, grid=200, check="pinocchio")
    assert result.traversal_time == pytest.approx(0.4 / v, rel=1e-12)
    assert result.check.max_velocity_ratio == pytest.approx(1.0, abs=1e-12)
    assert result.check.max_torque_ratio < 0.1


def test_metamorphic_torque_units():
    """Masses, friction and torque limits scaled together by 10^+-3 leave T unchanged."""
    path = load_path("paper-ellipse")
    base = plan(load_robot("planar2"), path).traversal_time
    for scale in (1e-3, 1e3):
        robot = load_robot("planar2")
        robot = robot.with_scaled_inertia(scale).with_friction(robot.damping * scale)
        # gravity torques scale with the masses too: a1..a4 all scale by `scale`
        robot = robot.with_torque_limits(robot.torque_limits * scale)
        assert plan(robot, path).traversal_time == pytest.approx(base, rel=1e-9)


def test_metamorphic_tighter_limits_never_faster():
    robot, path = load_robot("ur5"), load_path("ur5-demo")
    times = [plan(robot, path, Limits(torque_scale=k)).traversal_time for k in (1.0, 0.8, 0.6)]
    assert times[0] <= times[1] <= times[2]
    loose = plan(robot, path, Limits(velocity=False)).traversal_time
    assert loose <= times[0]


def test_metamorphic_sqrt_scaling_without_gravity_and_friction():
    """With gravity and friction off, torque limits x lambda scale T by 1/sqrt(lambda)."""
    robot = load_robot("lab2", damping=0.0)
    path = load_path("paper-ellipse")
    base = plan(robot, path).traversal_time
    for lam in (0.25, 4.0):
        t = plan(robot, path, Limits(torque_scale=lam)).traversal_time
        assert t == pytest.approx(base / np.sqrt(lam), rel=1e-6)


def test_gravity_infeasible_path_is_explained():
    with pytest.raises(InfeasiblePathError,
                       match=r"no motion is possible at s in \[.*\]: torque shoulder needs"):
        plan(load_robot("planar2"), load_path("paper-ellipse"), Limits(torque_scale=0.2))


def test_start_speed_above_the_mvc():
    with pytest.raises(InfeasiblePathError,
                       match=r"start speed 10 1/s lies above the maximum velocity curve"):
        plan(load_robot("lab2"), load_path("paper-ellipse"), Limits(start_speed=10.0))


def test_start_speed_too_high_to_stop():
    robot = load_robot("lab2", damping=0.0)
    with pytest.raises(InfeasiblePathError, match=r"start speed .* is too high"):
        plan(robot, Path("short", lambda s: np.array([0.01, 0.0]) * s, 0.0, 1.0),
             Limits(start_speed=100.0))


def test_bad_planner_options():
    from timescale import TimescaleError

    proj = project(load_robot("lab2"), load_path("paper-ellipse"))
    with pytest.raises(TimescaleError, match=r"grid 2: expected an integer from 4 to 100000"):
        plan(proj, grid=2)
    with pytest.raises(TimescaleError, match=r"method 'fast'"):
        plan(proj, method="fast")
    with pytest.raises(TimescaleError,
                       match=r"acceleration limits \[1.0\]: expected 2 finite values"):
        plan(proj, limits=Limits(acceleration=[1.0]))
    with pytest.raises(TimescaleError, match=r"torque scale -1"):
        Limits(torque_scale=-1)


def test_cross_check_report():
    constraints = PathConstraints(project(load_robot("lab2"), load_path("paper-ellipse")))
    pp = plan_phase_plane(constraints, 1000)
    col = plan_collocation(constraints, 400, warm_start=pp)
    report = cross_check(pp, col)
    assert 0 < report.relative_time_difference < 2e-3
    assert report.max_speed_difference < 0.1
    assert 0 < report.where_s < 2 * np.pi


# Found by a random sweep: a planar2 spline whose acceleration-row zero-inertia point
# puts a corner of the MVC at a node, where a cell's cubic cut above the MVC and
# exceeded the acceleration limit by 0.36 %.  Waypoints logged with .tolist().
CORNER_WAYPOINTS = [[-1.816916651474652, 0.04735854013001856],
                    [1.8224625313972678, -0.44488387763213605],
                    [-1.048018792212797, 0.24600807431557553],
                    [-0.7912919314202023, 1.8783905458829995],
                    [-1.8261488500226164, -1.2899650424746216]]


@pytest.mark.parametrize("grid", [600, 2000])
def test_mvc_corner_regression(grid):
    from timescale import spline_path

    c = PathConstraints(project(load_robot("planar2"), spline_path(CORNER_WAYPOINTS)),
                        Limits(acceleration=[15.0, 15.0]))
    assert dense_check(c, plan_phase_plane(c, grid)).max_ratio <= DENSE


def test_a_plan_never_stands_still_inside_the_path():
    """ur5-demo at 0.25 x torque: gravity needs 1.7 % more than shoulder_lift_joint's limit
    on a short stretch.  No speed carries the robot through, so there is no plan (before
    this check, one was returned that stood still there: T = 3e148 s)."""
    import re

    import pinocchio as pin

    robot, path = load_robot("ur5"), load_path("ur5-demo")
    with pytest.raises(InfeasiblePathError) as info:
        plan(robot, path, Limits(torque_scale=0.25))
    msg = str(info.value)
    found = re.search(r"joint 'shoulder_lift_joint' needs ([\d.]+) N m at rest \(gravity\) for "
                      r"s in \[([\d.]+), ([\d.]+)\], more than its limit ([\d.]+) N m", msg)
    assert found, msg
    need, s_lo, s_hi, limit = (float(v) for v in found.groups())
    j = robot.joint_names.index("shoulder_lift_joint")
    assert limit == pytest.approx(0.25 * robot.torque_limits[j], rel=1e-6)
    # Pinocchio's gravity over the stretch: above the limit inside, the peak as reported
    s = np.linspace(s_lo, s_hi, 200)
    model = robot.pinocchio_model
    data = model.createData()
    g = np.array([pin.computeGeneralizedGravity(model, data, q)[j] for q in path(s)[0]])
    assert np.all(np.abs(g) > limit) and np.abs(g).max() == pytest.approx(need, rel=1e-3)
    assert 0 < s_hi - s_lo < 0.1


def test_end_speed_that_cannot_be_reached():
    """lab2 on the ellipse can arrive at most at about s' = 3.099 (at full torque from
    s = 3 pi / 2); asking for 3.1 is an error, not a plan that arrives slower."""
    with pytest.raises(InfeasiblePathError, match=r"end speed 3.1 1/s cannot be reached: .* "
                                                  r"at most 3.09\d* 1/s at s = 6.28319"):
        plan(load_robot("lab2"), load_path("paper-ellipse"), Limits(end_speed=3.1))


@pytest.mark.parametrize("which", ["start", "end"])
def test_end_speed_exactly_on_the_limit_curve(which):
    """A natural spline (f' != 0 at its ends) starting or ending exactly on the joint-
    velocity limit curve: both planners solve it (collocation used to report
    Infeasible_Problem_Detected), and agree on the time."""
    from timescale.data import models_dir
    from timescale.path.paths import read_waypoints_csv, spline_path

    robot = load_robot("ur5")
    path = spline_path(read_waypoints_csv(models_dir() / "paths" / "ur5-demo.csv"),
                       end_condition="natural", name="ur5-natural")
    dyn = project(robot, path)
    at = 0.0 if which == "start" else 1.0
    x_vel, _ = PathConstraints(dyn).velocity_curve(np.array([at]))
    speed = float(np.sqrt(x_vel[0]))
    limits = Limits(start_speed=speed) if which == "start" else Limits(end_speed=speed)
    pp = plan(dyn, limits=limits, check="pinocchio")
    col = plan(dyn, limits=limits, method="collocation", grid=400)
    assert pp.profile.sdot(np.array([at]))[0] == pytest.approx(speed, rel=1e-12)
    assert col.profile.sdot(np.array([at]))[0] == pytest.approx(speed, rel=1e-6)
    assert pp.check.max_ratio <= DENSE
    # collocation (limits at its nodes only) is slower by O(1/N), never faster than the
    # admissible phase-plane plan by more than its between-node excess
    assert -1e-3 < col.traversal_time / pp.traversal_time - 1 < 2e-3


@pytest.mark.parametrize("equal", [True, False])
def test_parabola_peak_bound_used_to_skip_groups(equal):
    """Certification skips the parabola through a group of points whose highest value plus
    ``_PEAK_BOUND`` times their spread stays under 1: hold the bound to the parabolas
    themselves, evaluated densely on each interval (independent of the certification's own
    peaks, ``certify_kernel.c``)."""
    from timescale.planning.admissibility import _PEAK_BOUND, EXTRA_TAU

    tau = np.linspace(0.0, 1.0, 9) if equal else EXTRA_TAU
    rng = np.random.default_rng(7)
    v = rng.uniform(0.0, 1.0, (4000, tau.size))
    worst = 0.0
    for i in range(1, tau.size - 1):
        t = tau[i - 1:i + 2]
        dense = np.linspace(t[0], t[2], 201)
        # Lagrange form of the parabola through the three points
        basis = [np.prod([(dense - t[m]) / (t[j] - t[m]) for m in range(3) if m != j], axis=0)
                 for j in range(3)]
        par = sum(v[:, i - 1 + j, None] * basis[j] for j in range(3))
        concave = np.diff(np.diff(v[:, i - 1:i + 2]) / np.diff(t))[:, 0] < 0
        over = par.max(axis=1) - v.max(axis=1)
        spread = v.max(axis=1) - v.min(axis=1)
        worst = max(worst, float((over[concave] / spread[concave]).max()))
    assert 0.1 < worst < _PEAK_BOUND      # the bound holds, and is not vacuous


def test_compiled_dense_check_equals_pinocchio():
    """plan()'s default re-check (the robot's compiled inverse dynamics, batched) gives
    Pinocchio's ratios on the same exported motion (``plan(check="pinocchio")``, at the
    same points): a ur5 with friction, torque, velocity and acceleration limits (torques
    agree to 1e-12 N m; ratios to 1e-9 leaves room)."""
    robot = load_robot("ur5", damping=2.0)
    result = plan(robot, load_path("ur5-demo"), Limits(acceleration=[12] * 6))
    fast = result.check
    slow = plan(robot, load_path("ur5-demo"), Limits(acceleration=[12] * 6),
                check="pinocchio").check
    assert fast.points == slow.points
    for what in ("max_torque_ratio", "max_velocity_ratio", "max_acceleration_ratio"):
        assert getattr(fast, what) == pytest.approx(getattr(slow, what), rel=1e-9, abs=1e-12)
    assert fast.worst_torque_joint == slow.worst_torque_joint
    with pytest.raises(TimescaleError, match="check 'fast'"):
        plan(robot, load_path("ur5-demo"), check="fast")


def test_no_limit_no_ratio():
    """A limit that was not asked for has no ratio (None, null in the JSON), not 0."""
    import json

    result = plan(load_robot("lab2"), load_path("paper-ellipse"), Limits(velocity=False))
    assert result.check.max_acceleration_ratio is None
    assert result.check.max_velocity_ratio is None
    report = json.loads(json.dumps(result.summary()))
    assert report["max_acceleration_ratio"] is None and report["max_velocity_ratio"] is None
    assert result.check.max_ratio == result.check.max_torque_ratio
    limited = plan(load_robot("lab2"), load_path("paper-ellipse"),
                   Limits(acceleration=[50.0, 50.0]))
    assert 0 < limited.check.max_acceleration_ratio <= DENSE


def test_an_end_speed_on_a_clamped_spline_is_said_to_have_no_effect():
    """On a clamped spline (f' = 0 at both ends) the joints are at rest at the ends
    whatever s' is: a requested start or end speed changes nothing, and plan() says so
    (an outside audit found it silently ignored); a speed above what the rows allow at
    that end (0.957 1/s at ur5-demo's end) is refused there, as at the start."""
    robot = load_robot("ur5", damping=0.0)
    base = plan(robot, load_path("ur5-demo"))
    asked = plan(robot, load_path("ur5-demo"), Limits(start_speed=0.2, end_speed=0.5))
    assert asked.traversal_time == base.traversal_time
    assert sum("has no effect" in w for w in asked.warnings) == 2
    assert not any("has no effect" in w for w in base.warnings)
