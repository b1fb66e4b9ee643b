"""Our phase-plane time against toppra's (friction off: toppra has no viscous term).

toppra's reachability analysis with the constant-acceleration parametriser is
conservative by O(1/N); at N = 2000 our time must lie within 0.5 % of it (and
not above it: both enforce the same limits, ours exactly).
"""

from __future__ import annotations

import pytest
from toppra_reference import solve_toppra

from timescale import load_path, load_robot
from timescale.planning.constraints import Limits
from timescale.planning.planner import plan

pytest.importorskip("toppra")

CASES = [("ur5", "ur5-demo", [12.0] * 6), ("panda", "panda-demo", [10.0] * 7)]


@pytest.mark.parametrize("robot_name,path_name,acc", CASES)
def test_time_within_half_a_percent_of_toppra(robot_name, path_name, acc):
    robot = load_robot(robot_name, damping=0.0)
    path = load_path(path_name)
    limits = Limits(acceleration=acc)
    ours = plan(robot, path, limits, grid=1000, check="pinocchio")
    theirs = solve_toppra(robot, path, limits, grid=2000)
    assert abs(ours.traversal_time - theirs.traversal_time) / theirs.traversal_time < 5e-3
    assert ours.traversal_time <= theirs.traversal_time * (1 + 1e-6)
    assert ours.check.max_ratio <= 1 + 1e-6
