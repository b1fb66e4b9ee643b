"""Minimum-time planning on a new path each call: timescale's plan() against toppra and
Drake's Toppra, at the same limits and, where asked, the same guarantee.

Run:  python benchmarks/bench_planner.py [--repeat R] [--waypoints 5,100,500,2000]
                                         [--robots ur5,panda] [--max-grid N] [--quick]
      python benchmarks/bench_planner.py --profile     (where plan()'s time goes)

What a user does: plan a path they have not planned before.  For each robot (ur5,
panda; friction off: toppra has none) and number of waypoints K, R random paths are
made from one seed (K = 5: random waypoints inside the joint ranges; K > 5: a random
5-waypoint spline resampled at K points, as inverse kinematics of a smooth Cartesian
path would give), with the robot's torque and joint-velocity limits, at rest at both
ends.  Each path is planned by each tool in turn in one process (ours, then toppra,
then Drake, path after path), so nothing is re-used but what a process keeps:

* ``timescale plan()``, all of it, at its default grid: projection, the phase-plane
  planner with its certification rounds, trajectory, and its dense re-check;
* ``toppra``: ``TOPPRA`` + ``ParametrizeConstAccel`` on toppra's own
  ``SplineInterpolator`` through the same knots and waypoints (checked equal to ours:
  q, f', f'' to 1e-9), torque through ``pinocchio.rnea``, constraints and instance built
  each call: at N = 1000 gridpoints; at the first N of 1000, 2000, 4000, ... whose time is
  within 0.1 % of ours ("equal time"); and at the first N whose exported motion holds
  the limits to 1 + 1e-6 ("same guarantee"; and the same away from the ends, in the
  cells 1 % of the path's length or more from both ends: a path leaving and reaching
  rest with f' = 0 has zero inertia along it there, and toppra's first and last cells
  exceed the torque limits 2-4x at every N, growing with N at the end), up to
  ``--max-grid`` (else "> N": then its time at the largest N tried, a lower bound);
* Drake's ``Toppra`` (pydrake, where it installs) at N = 1000, on Drake's cubic through
  the same knots (checked equal to ours) and the same URDF (inverse dynamics checked
  equal to Pinocchio's).

"Held to" is the same check for every tool (:func:`references.motion_ratio`, outside
the timing): its own exported motion's ``q, q', q''`` at dense times, torques by
``pinocchio.rnea``, joint velocities; the largest ratio to a limit.  Rounds and
projection points are counted on a second, untimed plan() of the same path (the sweep
and certification rounds; every ``s`` at which a1..a4 were evaluated, duplicates
counted); re-check points are ``plan().check.points``.  The first plan in a fresh
process (``python -c``: import, load the compiled libraries from the disk cache, build
the path, plan) is timed once per row for each tool.  Times are medians over the R
paths; ratios are the other tool's time over ours (> 1: ours is faster).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from references import DrakeToppra, drake_available, motion_ratio
from toppra_reference import solve_toppra, toppra_spline

import timescale.planning.phase_plane as phase_plane
from timescale import load_robot, spline_path
from timescale.errors import TimescaleError
from timescale.planning.constraints import Limits
from timescale.planning.planner import plan
from timescale.projection import project

ROBOTS = ("ur5", "panda")
SIZES = (5, 100, 500, 2000)
LIMITS = Limits()  # the robot's torque and joint-velocity limits, at rest at both ends
EQUAL_TIME = 1e-3  # "equal time": |T_toppra / T_ours - 1| at most this
GUARANTEE = 1e-6  # "same guarantee": the exported motion within 1 + this of every limit
SEED = 20261214
HERE = Path(__file__).resolve().parent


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


# -- the dense check of each tool's exported motion ------------------------------------
def ours_ratio(robot, result) -> tuple[float, float]:
    """Pinocchio on our exported motion (``trajectory.sample(t)``), in our cells: the
    largest ratio, and away from the ends (:func:`references.motion_ratio`)."""
    traj = result.trajectory

    def motion(t):
        m = traj.sample(t)
        return m.q, m.qd, m.qdd
    node_t = result.profile.time_at(result.profile.s)
    return motion_ratio(robot, result.constraints.torque_max,
                        result.constraints.velocity_max, motion, node_t, result.profile.s)


def toppra_ratio(robot, constraints, top) -> tuple[float, float]:
    """Pinocchio on toppra's exported motion (its parametriser's ``traj(t, order)``), in
    its cells (gridpoint times from its ``sd`` at the gridpoints, as it computes them)."""
    traj = top.trajectory
    ds, v = np.diff(top.grid), top.sdot
    node_t = np.concatenate([[0.0], np.cumsum(2 * ds / (v[:-1] + v[1:]))])
    return motion_ratio(robot, constraints.torque_max, constraints.velocity_max,
                        lambda t: (traj(t, 0), traj(t, 1), traj(t, 2)), node_t, top.grid)


# -- rounds and points, counted on an untimed plan() -----------------------------------
def plan_counts(robot, path) -> tuple[int, int, int]:
    """(certification rounds, projection points, ``info['backoff']['rounds']``) of one
    plan() of ``path``: ``certify`` and ``ProjectedDynamics.sample`` wrapped to count."""
    dynamics = project(robot, path)
    calls, points = [0], [0]
    sample, certify = dynamics.sample, phase_plane.certify

    def counted_sample(s):
        points[0] += np.size(s)
        return sample(s)

    def counted_certify(*args, **kwargs):
        calls[0] += 1
        return certify(*args, **kwargs)
    dynamics.sample = counted_sample
    phase_plane.certify = counted_certify
    try:
        result = plan(dynamics, None, LIMITS)
    finally:
        phase_plane.certify = certify
    return calls[0], points[0], int(result.profile.info["backoff"]["rounds"])


# -- the first plan in a fresh process -------------------------------------------------
OURS_FIRST = """
import time; t0 = time.perf_counter()
import sys, numpy as np
from timescale import load_robot, spline_path
from timescale.errors import TimescaleError
from timescale.planning.planner import plan
robot = load_robot({name!r}, damping=0.0)
plan(robot, spline_path(np.load(sys.argv[1]), name="random"))
print(time.perf_counter() - t0)
"""

TOPPRA_FIRST = """
import time; t0 = time.perf_counter()
import sys, numpy as np, pinocchio as pin, toppra as ta
import toppra.algorithm as algo, toppra.constraint as constraint
ta.setup_logging("WARNING")
full = pin.buildModelFromUrdf({urdf!r})
keep = {joints!r}
lock = [full.getJointId(n) for n in full.names[1:] if n not in keep]
model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
data = model.createData()
wp, knots = np.load(sys.argv[1]), np.load(sys.argv[2])
path = ta.SplineInterpolator(knots, wp, bc_type="clamped")
tau, v = np.array({tau!r}), np.array({vel!r})
cons = [constraint.JointTorqueConstraint(lambda q, qd, qdd: pin.rnea(model, data, q, qd, qdd),
                                         np.c_[-tau, tau], np.zeros(tau.size)),
        constraint.JointVelocityConstraint(np.c_[-v, v])]
grid = np.linspace(*path.path_interval, 1001)
traj = algo.TOPPRA(cons, path, gridpoints=grid,
                   parametrizer="ParametrizeConstAccel").compute_trajectory(0, 0)
assert traj is not None
print(time.perf_counter() - t0)
"""


def first_call_seconds(robot, path) -> tuple[float, float]:
    """Wall time (s) of the first plan of ``path`` in a fresh Python process: ours (import
    timescale, load the robot, plan), toppra (import it and Pinocchio, build the model
    from the URDF, its spline, solve at N = 1000)."""
    with tempfile.TemporaryDirectory() as tmp:
        wp, knots = Path(tmp) / "wp.npy", Path(tmp) / "knots.npy"
        np.save(wp, path.waypoints)
        np.save(knots, path.spline[0])
        out = []
        for code, args in ((OURS_FIRST.format(name=robot.name), [wp]),
                           (TOPPRA_FIRST.format(
                               urdf=str(robot.source), joints=list(robot.joint_names),
                               tau=robot.torque_limits.tolist(),
                               vel=robot.limits.velocity.tolist()), [wp, knots])):
            run = subprocess.run([sys.executable, "-c", code, *map(str, args)],
                                 capture_output=True, text=True, check=True)
            out.append(float(run.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


# -- one path ---------------------------------------------------------------------------
def one_path(robot, path, drake, max_grid: int) -> dict:
    """Every tool on one new path (timed calls in this order: ours, toppra N = 1000,
    Drake, then toppra's searches), then the untimed checks and counts."""
    top_path = toppra_spline(path)
    drake_path = drake.drake_path(path) if drake else None
    t0 = time.perf_counter()
    ours = plan(robot, path, LIMITS)
    row = {"ours": time.perf_counter() - t0, "T": ours.traversal_time}
    top = solve_toppra(robot, path, LIMITS, grid=1000, toppra_path=top_path)
    row["toppra"], row["T_toppra"] = top.solve_time, top.traversal_time
    if drake:
        try:
            row["T_drake"], row["drake"] = drake.solve(drake_path, LIMITS, 1000)
        except TimescaleError:  # (counted: "failed on k/R")
            row["T_drake"] = row["drake"] = None
    row["held_ours"], row["held_ours_inner"] = ours_ratio(robot, ours)
    n, found = 1000, {"equal": None, "same": None, "inner": None}
    while True:
        if found["equal"] is None and \
                abs(top.traversal_time / ours.traversal_time - 1) <= EQUAL_TIME:
            found["equal"] = (n, top.solve_time)
        whole, inner = toppra_ratio(robot, ours.constraints, top)
        if n == 1000:
            row["held_toppra"], row["held_toppra_inner"] = whole, inner
        row["held_toppra_last"], row["held_toppra_inner_last"] = whole, inner
        row["T_toppra_last"] = top.traversal_time
        for key, ratio in (("same", whole), ("inner", inner)):
            if found[key] is None and ratio <= 1 + GUARANTEE:
                found[key] = (n, top.solve_time)
        if all(found.values()) or 2 * n > max_grid:
            break
        n *= 2
        top = solve_toppra(robot, path, LIMITS, grid=n, toppra_path=top_path)
    row["N_last"] = n
    for key, got in found.items():  # not reached: (-N, time) of the largest grid tried
        row[key] = got or (-n, top.solve_time)
    row["rounds"], row["points"], row["info_rounds"] = plan_counts(robot, path)
    row["recheck"] = ours.check.points
    return row


def _worst(rows: list[dict], key: str, digits: int) -> str:
    """The worst ratio over the paths, of the whole motion (and away from the ends: the
    same key with ``_inner`` after ``held_ours`` / ``held_toppra``)."""
    inner = key.replace("ours", "ours_inner", 1).replace("toppra", "toppra_inner", 1)
    return (f"{max(r[key] for r in rows):.{digits}f} "
            f"({max(r[inner] for r in rows):.{digits}f})")


def _ms(t: float) -> str:
    return f"{t * 1e3:.1f} ms" if t < 1 else f"{t:.2f} s"


def _searched(rows: list[dict], key: str, ours: float) -> str:
    """Median N and time of a search over the paths; "> N" where some path did not get
    there (then its time is that of the largest grid tried: a lower bound)."""
    ns = [r[key][0] for r in rows]
    t = float(np.median([r[key][1] for r in rows]))
    missed = sum(n < 0 for n in ns)
    n_text = f"{int(np.median(np.abs(ns)))}"
    if missed:
        return (f"> {max(abs(n) for n in ns)} on {missed}/{len(ns)}: > {_ms(t)} "
                f"| > {t / ours:.2f}×")
    return f"{_ms(t)} ({n_text}) | {t / ours:.2f}×"


def table(robot_names, sizes, repeat: int, max_grid: int, first: bool) -> None:
    drake_ok = drake_available()
    print("| robot | waypoints | timescale plan(), new path | toppra N=1000 | ratio "
          "| toppra, equal time (N) | ratio | toppra, same guarantee (N) | ratio "
          "| toppra, same guarantee away from the ends (N) | ratio "
          "| Drake Toppra N=1000 | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    facts = []
    for name in robot_names:
        robot = load_robot(name, damping=0.0)
        drake = DrakeToppra(robot) if drake_ok else None
        rng = np.random.default_rng(SEED)
        warm = random_path(robot, 5, np.random.default_rng(SEED + 1))
        plan(robot, warm, LIMITS)  # load the robot's libraries (compiled once, cached)
        solve_toppra(robot, warm, LIMITS, toppra_path=toppra_spline(warm))
        for k in sizes:
            rows = [one_path(robot, random_path(robot, k, rng), drake, max_grid)
                    for _ in range(repeat)]
            med = {key: float(np.median([r[key] for r in rows]))
                   for key in ("ours", "toppra")}
            o = med["ours"]
            drake_cells = "not installed | -"
            if drake:
                ok = [r["drake"] for r in rows if r["drake"] is not None]
                failed = f" (failed on {len(rows) - len(ok)}/{len(rows)})" if \
                    len(ok) < len(rows) else ""
                drake_cells = (f"{_ms(float(np.median(ok)))}{failed} | "
                               f"{float(np.median(ok)) / o:.2f}×" if ok else
                               f"failed on {len(rows)}/{len(rows)} | -")
            print(f"| {name} | {k} | {_ms(o)} | {_ms(med['toppra'])} | "
                  f"{med['toppra'] / o:.2f}× | {_searched(rows, 'equal', o)} | "
                  f"{_searched(rows, 'same', o)} | {_searched(rows, 'inner', o)} | "
                  f"{drake_cells} |", flush=True)
            fresh = first_call_seconds(robot, random_path(robot, k, rng)) if first else None
            facts.append((name, k, rows, fresh))
    print()
    print("| robot | waypoints | T toppra(1000) / T ours | T toppra(largest N) / T ours "
          "| T Drake(1000) / T ours "
          "| held to, ours (away from the ends) | toppra N=1000 (away) "
          "| toppra at the largest N tried (away) | rounds per plan "
          "| projection points per plan | re-check points "
          "| first plan, fresh process: ours | toppra |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, k, rows, fresh in facts:
        def med(key, rows=rows):
            return float(np.median([r[key] for r in rows]))
        rounds = [r["rounds"] for r in rows]
        drake_ok_rows = [r for r in rows if r.get("T_drake") is not None]
        drake_t = (f"{np.median([r['T_drake'] / r['T'] for r in drake_ok_rows]):.5f}"
                   if drake_ok_rows else "-")
        fresh_cells = f"{fresh[0]:.2f} s | {fresh[1]:.2f} s" if fresh else "- | -"
        print(f"| {name} | {k} | {np.median([r['T_toppra'] / r['T'] for r in rows]):.5f} | "
              f"{np.median([r['T_toppra_last'] / r['T'] for r in rows]):.5f} | "
              f"{drake_t} | {_worst(rows, 'held_ours', 9)} | {_worst(rows, 'held_toppra', 4)} | "
              f"{_worst(rows, 'held_toppra_last', 4)} at {max(r['N_last'] for r in rows)} | "
              f"{int(np.median(rounds))} ({min(rounds)}-{max(rounds)}) | "
              f"{int(med('points')):,} | {int(med('recheck')):,} | {fresh_cells} |")
    if not drake_ok:
        print("\n(Drake's column skipped: pydrake does not import here; pip install drake)")
    mismatch = [(r["rounds"], r["info_rounds"]) for _, _, rows, _ in facts for r in rows
                if r["rounds"] != r["info_rounds"] + 1]
    if mismatch:
        print(f"\n(certify calls != info['backoff']['rounds'] + 1 on: {mismatch})")


# -- where the time goes ------------------------------------------------------------------
def profile_report(robot_name: str = "ur5", waypoints: int = 5, paths: int = 10,
                   top: int = 15) -> None:
    """cProfile of plan() on ``paths`` new paths, summarised by module and by function."""
    robot = load_robot(robot_name, damping=0.0)
    rng = np.random.default_rng(SEED)
    plan(robot, random_path(robot, waypoints, rng), LIMITS)
    made = [random_path(robot, waypoints, rng) for _ in range(paths)]
    t0 = time.perf_counter()
    for path in made:  # (the same paths without the profiler, for its overhead)
        plan(robot, path, LIMITS)
    bare = (time.perf_counter() - t0) / paths
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    for path in made:
        plan(robot, path, LIMITS)
    prof.disable()
    wall = (time.perf_counter() - t0) / paths
    stats = pstats.Stats(prof, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())
    print(f"plan(), {robot_name}, {waypoints} waypoints, {paths} new paths: "
          f"{wall * 1e3:.1f} ms a plan under the profiler, {bare * 1e3:.1f} ms without\n")
    by_module: dict[str, float] = defaultdict(float)
    for (file, _, _), v in stats.stats.items():
        by_module[_module(file)] += v[2]
    print("| module (own time) | ms a plan | share |\n|---|---:|---:|")
    for mod, t in sorted(by_module.items(), key=lambda kv: -kv[1])[:top]:
        print(f"| {mod} | {t / paths * 1e3:.2f} | {t / total:.1%} |")
    print("\n| function (own time) | calls a plan | ms a plan | share | cumulative ms |"
          "\n|---|---:|---:|---:|---:|")
    for (file, line, fn), v in sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:top]:
        print(f"| {_module(file)}:{line} {fn} | {v[1] / paths:.0f} | {v[2] / paths * 1e3:.2f} "
              f"| {v[2] / total:.1%} | {v[3] / paths * 1e3:.2f} |")
    print("\n| timescale function (cumulative) | calls a plan | cumulative ms | share |"
          "\n|---|---:|---:|---:|")
    ours = [(k, v) for k, v in stats.stats.items() if "timescale" in k[0]]
    for (file, line, fn), v in sorted(ours, key=lambda kv: -kv[1][3])[:top]:
        print(f"| {_module(file)}:{line} {fn} | {v[1] / paths:.0f} | {v[3] / paths * 1e3:.2f} "
              f"| {v[3] / total:.1%} |")


def _module(file: str) -> str:
    """A short module name for a profiler file entry (built-ins as ``~``)."""
    if file == "~":
        return "(built-in / C)"
    parts = Path(file).with_suffix("").parts
    for root in ("timescale", "numpy", "casadi", "scipy", "pinocchio"):
        if root in parts:
            return ".".join(parts[parts.index(root):])
    return Path(file).name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="new paths per row")
    parser.add_argument("--waypoints", default=",".join(map(str, SIZES)))
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--max-grid", type=int, default=32000,
                        help="largest toppra N the searches try")
    parser.add_argument("--no-first-call", action="store_true",
                        help="skip the fresh-process timings")
    parser.add_argument("--quick", action="store_true",
                        help="1 path per row, 5 and 500 waypoints, toppra up to N = 16000")
    parser.add_argument("--profile", action="store_true",
                        help="where plan()'s time goes (ur5, 5 waypoints), nothing else")
    args = parser.parse_args()
    if args.profile:
        profile_report()
        return
    sizes = [int(k) for k in args.waypoints.split(",")]
    if args.quick:
        args.repeat, sizes, args.max_grid = 1, [5, 500], 16000
    t0 = time.perf_counter()
    print(json.dumps({"repeat": args.repeat, "waypoints": sizes, "max_grid": args.max_grid,
                      "drake": drake_available()}))
    table(args.robots.split(","), sizes, args.repeat, args.max_grid, not args.no_first_call)
    print(f"\n(run: {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
