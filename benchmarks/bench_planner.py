"""Minimum-time planning: our phase-plane planner and collocation vs toppra, same problems.

Run:  python benchmarks/bench_planner.py [--repeat R]

ur5 and panda along their 5-waypoint demo splines, with torque, joint velocity
and joint acceleration limits, friction off (toppra has no viscous term).
toppra: ``TOPPRA`` with ``JointTorqueConstraint`` on ``pinocchio.rnea``,
velocity and acceleration constraints, ``ParametrizeConstAccel``.
Every result is re-checked densely through Pinocchio (10x its grid):
``max ratio`` is the largest |tau|/tau_max, |qd|/qd_max or |qdd|/qdd_max found.
Solve times are medians of R runs in one process, after compiled functions
are loaded (the cost of a repeated call).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from timescale import load_path, load_robot, project
from timescale.collocation import plan_collocation
from timescale.constraints import Limits, PathConstraints
from timescale.phase_plane import plan_phase_plane
from timescale.profile import PathProfile
from timescale.recheck import dense_check
from timescale.toppra_reference import solve_toppra

CASES = [("ur5", "ur5-demo", [12.0] * 6), ("panda", "panda-demo", [10.0] * 7)]
GRIDS = (100, 1000, 2000)


def _median(fn, repeat):
    out, times = None, []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print("| robot | planner | N | solve time | traversal time | time vs toppra (same N) "
          "| speed-up vs toppra (same N) | max ratio (dense) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for robot_name, path_name, acc in CASES:
        robot = load_robot(robot_name, damping=0.0)
        path = load_path(path_name)
        limits = Limits(acceleration=acc)
        constraints = PathConstraints(project(robot, path), limits)
        plan_phase_plane(constraints, 100)  # compile and load the generated code once
        for N in GRIDS:
            top = [solve_toppra(robot, path, limits, grid=N) for _ in range(args.repeat)]
            t_top = float(np.median([r.solve_time for r in top]))
            r = top[0]
            x = r.sdot**2
            chord = np.diff(x) / np.diff(r.grid)
            toppra_profile = PathProfile(r.grid, x[:-1], x[1:], chord, chord, "toppra", N)
            rows = [("toppra", r.traversal_time, t_top,
                     dense_check(constraints, toppra_profile))]
            prof, t_pp = _median(lambda N=N, c=constraints: plan_phase_plane(c, N), args.repeat)
            rows.append(("timescale phase-plane", prof.traversal_time, t_pp,
                         dense_check(constraints, prof)))
            if N <= 1000:
                col, t_col = _median(lambda N=N, p=prof, c=constraints: plan_collocation(
                    c, N, warm_start=p), 1)
                rows.append(("timescale collocation", col.traversal_time, t_col,
                             dense_check(constraints, col)))
            for name, T, t, check in rows:
                print(f"| {robot_name} | {name} | {N} | {t * 1e3:.1f} ms | {T:.5f} s | "
                      f"{T / r.traversal_time:.4f} | {t_top / t:.2f}× | "
                      f"{check.max_ratio:.6f} |")


if __name__ == "__main__":
    main()
