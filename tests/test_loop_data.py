"""The plan as data in the closed-loop step: the tables equal the plan, and a new plan of
the same robot and controller compiles nothing."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from timescale import execute, load_path, load_robot, plan, spline_path
from timescale.codegen.compile import stats
from timescale.simulation.loop_data import ProfileData, SplineData, capacity, spline_of


@pytest.fixture(scope="module")
def ur5_plan():
    return plan(load_robot("ur5", damping=0.5), load_path("ur5-demo"))


def _points(nodes: np.ndarray, rng) -> np.ndarray:
    """Random points, every node, and points a hair either side of each node."""
    lo, hi = nodes[0], nodes[-1]
    near = np.concatenate([nodes[1:-1] - 1e-12, nodes[1:-1] + 1e-12])
    return np.sort(np.concatenate([rng.uniform(lo, hi, 500), nodes, near]))


def test_spline_table_equals_the_path(ur5_plan):
    """The step's lookup against the path's own numpy pieces (binary search + Horner)."""
    path = ur5_plan.constraints.dynamics.path
    spline = spline_of(path)
    cap = capacity(spline.segments)
    data = spline.pack(cap)
    s, d = ca.SX.sym("s"), ca.SX.sym("d", data.size)
    fn = ca.Function("f", [s, d], list(SplineData.sx(s, d, cap, path.dim)))
    pts = _points(spline.knots, np.random.default_rng(3))
    got = [np.array([np.asarray(fn(x, data)[i]).ravel() for x in pts]) for i in range(3)]
    want = path(pts)
    for g, w in zip(got, want):
        assert np.abs(g - w).max() <= 1e-12 * max(1.0, np.abs(w).max())


def test_profile_table_equals_the_plan(ur5_plan):
    """The step's lookup against the profile's own cells (searchsorted + Hermite)."""
    prof = ur5_plan.profile
    cap = capacity(prof.cells, 2048)
    data = ProfileData(prof).pack(cap)
    s, d = ca.SX.sym("s"), ca.SX.sym("d", data.size)
    fn = ca.Function("p", [s, d], list(ProfileData.sx(s, d, cap)))
    pts = _points(prof.s, np.random.default_rng(4))
    got = np.array([[float(v) for v in fn(x, data)] for x in pts])
    x, dx = prof.x(pts)
    assert np.abs(got[:, 0] - np.sqrt(x)).max() <= 1e-9
    assert np.abs(got[:, 1] - 0.5 * dx).max() <= 1e-9 * max(1.0, np.abs(dx).max())


def test_a_new_plan_compiles_nothing(ur5_plan):
    """Executing a plan of a new path (same robot, plant, controller and loop) loads the
    step compiled for the first: the path and profile are its data."""
    robot = ur5_plan.constraints.dynamics.robot
    first = execute(ur5_plan, robot, algorithm="alg2", kp=2500, kv=100)
    assert first.metrics["reached_end"]
    waypoints = load_path("ur5-demo").waypoints.copy()
    waypoints[2] += 0.1                                   # another path through the middle
    other = plan(robot, spline_path(waypoints, name="ur5-other"))
    before = stats["compiled"]
    second = execute(other, robot, algorithm="alg2", kp=2500, kv=100)
    assert stats["compiled"] == before
    m = second.metrics
    assert m["reached_end"] and m["end_error"] <= 1e-3
    assert m["reference_arrival_time"] == pytest.approx(other.traversal_time, rel=1e-2)
    # it followed the new path, not the old one
    assert second.record.q[-1] == pytest.approx(waypoints[-1], abs=1e-3)
    assert np.abs(second.record.q[len(second.record.t) // 2]
                  - first.record.q[len(first.record.t) // 2]).max() > 1e-2


def test_a_cached_step_loads_without_its_graph_and_is_keyed_by_content():
    """The closed-loop step's library is found by what it is made of (the robots' content,
    the loop's structure, the source): a second process loads it without building the
    step's graph at all, and a plant that differs in a number the step holds as a
    constant (its torque limits, a payload) gets another library, while the same robot
    loaded again gets the same one."""
    import dataclasses
    import subprocess
    import sys

    from timescale.simulation.closed_loop import _recipe
    from timescale.simulation.scenario import build, load_scenario

    script = ("import sys\nfrom timescale.simulation import closed_loop\n"
              "from timescale.simulation.run import simulate\n"
              "if sys.argv[1] == 'load':\n"
              "    def refuse(cfg):\n        raise AssertionError('built the step graph')\n"
              "    closed_loop.build_step = refuse\n"
              "print(simulate('ur5-payload', 'alg2').metrics['max_path_error'])\n")
    first, second = (subprocess.run([sys.executable, "-c", script, mode], capture_output=True,
                                    text=True) for mode in ("build", "load"))
    assert first.returncode == 0 and second.returncode == 0, second.stderr
    assert float(first.stdout) == float(second.stdout) > 0
    cfg, _ = build(load_scenario("ur5-payload"), "alg2")
    again, _ = build(load_scenario("ur5-payload"), "alg2")    # the same robots, rebuilt
    assert again.plant is not cfg.plant and _recipe(again) == _recipe(cfg)
    for other in (cfg.plant.with_torque_limits(100.0), cfg.plant.with_payload(1.0)):
        assert _recipe(dataclasses.replace(cfg, plant=other)) != _recipe(cfg)
    assert _recipe(dataclasses.replace(cfg, dt=cfg.dt / 2)) != _recipe(cfg)
