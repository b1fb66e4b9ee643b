"""Minimum-time planning on a new path each call: timescale's plan() against toppra.

Run:  python benchmarks/bench_planner.py [--repeat R] [--waypoints 5,100,500]

What a user does: plan a path they have not planned before.  For each robot (ur5,
panda) and number of waypoints K, R random paths are made (K = 5: random waypoints
inside the joint limits; K > 5: a random 5-waypoint spline resampled at K points,
as inverse kinematics of a smooth Cartesian path would give), with torque, joint
velocity and joint acceleration limits, friction off (toppra has none).  Each path
is planned once by each tool, so nothing is re-used but what a process keeps
(robot libraries loaded once):

* ``timescale plan()``: all of it - projection, phase-plane planner with its
  certification rounds, trajectory, and its dense re-check of the exported motion
  (the robot's compiled inverse dynamics; the "max ratio" columns re-check both tools'
  motions with Pinocchio, outside the timing);
* ``toppra``: ``TOPPRA`` + ``ParametrizeConstAccel`` on the same path (instance
  built each call), at N = 1000, and at "equal accuracy": the first N in 1000,
  2000, 4000, ... whose time is within 0.1 % of ours (ours holds its limits at every
  instant; toppra's are checked at its grid points only: the last column re-checks
  its exported motion the same way as ours).

The first plan() in a fresh process (``python -c``, libraries already on disk) is
timed separately: it includes importing timescale and loading the compiled code.
Times are medians over the R paths; ratios are toppra's time over ours (> 1: ours
is faster).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
from toppra_reference import solve_toppra

from timescale import load_robot, spline_path
from timescale.planning.constraints import Limits
from timescale.planning.planner import plan
from timescale.planning.profile import PathProfile
from timescale.planning.recheck import dense_check

ROBOTS = {"ur5": [12.0] * 6, "panda": [10.0] * 7}


def random_path(robot, waypoints: int, rng: np.random.Generator):
    """A random spline inside the middle of the joint ranges (see the module doc)."""
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    mid, span = 0.5 * (lo + hi), hi - lo
    base = mid + span * rng.uniform(-0.25, 0.25, (5, robot.n))
    if waypoints == 5:
        return spline_path(base, name="random")
    coarse = spline_path(base, name="coarse")
    return spline_path(coarse(np.linspace(0.0, 1.0, waypoints))[0], name="random")


def first_call_seconds(robot_name: str, waypoints: int) -> float:
    """Wall time of import + plan() of one new path in a fresh Python process."""
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import numpy as np\n"
        "from timescale import load_robot\n"
        "from timescale.planning.constraints import Limits\n"
        "from timescale.planning.planner import plan\n"
        "import sys; sys.path.insert(0, 'benchmarks')\n"
        "from bench_planner import random_path, ROBOTS\n"
        f"robot = load_robot({robot_name!r}, damping=0.0)\n"
        f"path = random_path(robot, {waypoints}, np.random.default_rng(987))\n"
        f"plan(robot, path, Limits(acceleration=ROBOTS[{robot_name!r}]))\n"
        "print(time.perf_counter() - t0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def toppra_check(constraints, result) -> float:
    """The same independent re-check as ours (Pinocchio on the exported motion, densely)
    of toppra's parameterisation: constant s'' per grid cell, as its parametriser has."""
    x = result.sdot**2
    chord = np.diff(x) / np.diff(result.grid)
    profile = PathProfile(result.grid, x[:-1], x[1:], chord, chord, "toppra", result.grid.size - 1)
    return dense_check(constraints, profile).max_ratio


def equal_accuracy(robot, path, limits, target: float) -> tuple[int, float, float]:
    """toppra at N = 1000, 2000, ... until within 0.1 % of ``target``: (N, time, T)."""
    n = 1000
    while True:
        r = solve_toppra(robot, path, limits, grid=n)
        if r.traversal_time <= target * 1.001 or n >= 64000:
            return n, r.solve_time, r.traversal_time
        n *= 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--waypoints", default="5,100,500")
    args = parser.parse_args()
    counts = [int(k) for k in args.waypoints.split(",")]
    print("| robot | waypoints | timescale plan(), new path | toppra N=1000 | ratio "
          "| toppra at equal accuracy (N) | ratio | timescale first call, fresh process "
          "| T toppra(1000) / T ours | max ratio, dense: ours | toppra(1000) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, acc in ROBOTS.items():
        robot = load_robot(name, damping=0.0)
        limits = Limits(acceleration=acc)
        rng = np.random.default_rng(20261214)
        plan(robot, random_path(robot, 5, rng), limits)  # load the robot's libraries once
        for k in counts:
            ours, theirs, equal, ns, worst, rel, worst_top = [], [], [], [], 0.0, [], 0.0
            for _ in range(args.repeat):
                path = random_path(robot, k, rng)
                t0 = time.perf_counter()
                result = plan(robot, path, limits)
                ours.append(time.perf_counter() - t0)
                # (outside the timing: Pinocchio on our exported motion, as for toppra's)
                worst = max(worst, dense_check(result.constraints, result.trajectory,
                                               dynamics="pinocchio").max_ratio)
                top = solve_toppra(robot, path, limits, grid=1000)
                theirs.append(top.solve_time)
                rel.append(top.traversal_time / result.traversal_time)
                worst_top = max(worst_top, toppra_check(result.constraints, top))
                n, t_eq, _ = equal_accuracy(robot, path, limits, result.traversal_time)
                equal.append(t_eq)
                ns.append(n)
            t_ours, t_top, t_eq = (float(np.median(v)) for v in (ours, theirs, equal))
            first = first_call_seconds(name, k)
            print(f"| {name} | {k} | {t_ours * 1e3:.1f} ms | {t_top * 1e3:.1f} ms | "
                  f"{t_top / t_ours:.2f}× | {t_eq * 1e3:.1f} ms ({int(np.median(ns))}) | "
                  f"{t_eq / t_ours:.2f}× | {first:.2f} s | {np.median(rel):.5f} | "
                  f"{worst:.9f} | {worst_top:.4f} |", flush=True)


if __name__ == "__main__":
    main()
