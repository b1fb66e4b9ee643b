"""The command line's grammar: every subcommand of ``timescale``, its options, help and
runnable examples (:func:`_parser`).  :mod:`timescale.app.cli` runs what it parses.
"""

from __future__ import annotations

import argparse

from ..bounds import MAX_GRID, PROJECT_MAX_POINTS, TRAJECTORY_CSV_MAX_ROWS

EPILOG = """examples:
  timescale paper --out paper-results
  timescale robots
  timescale plan --robot lab2 --path paper-ellipse --plot figure3.png
  timescale plan --robot ur5 --path ur5-demo --acceleration-limits 8,8,8,10,10,10 --json -
  timescale plan --robot panda --path panda-demo --out nominal.csv --dt 0.002
  timescale project --robot lab2 --path paper-ellipse --grid 9
  timescale sweep paper-mass --workers 2
"""

PLAN_EPILOG = """examples:
  timescale plan --robot lab2 --path paper-ellipse --plot figure3.png
  timescale plan --robot ur5 --path ur5-demo --method collocation --grid 400 --json -
  timescale plan --robot panda --path panda-demo --torque-scale 0.5 --out plan.npz

ROBOT is a built-in name (timescale robots) or a URDF file; PATH is a built-in
name (paper-ellipse, ur5-demo, panda-demo) or a CSV of joint-space waypoints
(one row a waypoint), splined on s in [0, 1] with zero path derivative at both
ends.  Limits: the robot's torque limits times --torque-scale; the URDF joint
velocity limits unless --no-velocity-limits; acceleration limits only if given.
Every plan is re-checked densely through Pinocchio (max_torque_ratio)."""


SWEEP_EPILOG = """examples:
  timescale sweep paper-mass --workers 2
  timescale sweep ur5-payload --out ur5-sweep
  timescale sweep paper-mass --out paper-sweep --resume
  timescale sweep ur5-payload --scheduler tcp://10.0.0.5:8786

SPEC is a shipped spec name (paper-mass, ur5-payload: models/sweeps/) or a TOML
file.  A real cluster: 'dask scheduler' on one machine, 'dask worker
tcp://HOST:8786' on each machine (timescale installed there), then
--scheduler tcp://HOST:8786."""


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors as one ``error:`` line like every other bad input."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        hint = ""
        if "expected one argument" in message:
            hint = " (a value that starts with '-' goes after '=', e.g. --option=-1,1)"
        self.exit(2, f"error: {message}{hint}; hint: see 'timescale {self.prog.split()[-1]} "
                  "--help'\n" if " " in self.prog else
                  f"error: {message}{hint}; hint: see 'timescale --help'\n")


def installed_version() -> str:
    """The installed distribution's version (``importlib.metadata``), or the package's own
    ``__version__`` when it runs from a source tree that was never installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("timescale")
    except PackageNotFoundError:
        from .. import __version__

        return __version__


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="timescale",
        description="Torque-limited path following by on-line trajectory time scaling "
                    "(Dahl & Nielsen): robot dynamics projected onto a path, compiled to C.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true",
                   help="on an error, print the traceback as well")
    p.add_argument("--version", action="version", version=f"timescale {installed_version()}",
                   help="print the installed version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    pa = sub.add_parser(
        "paper", help="reproduce the paper's case end to end (figures, summary table)",
        description="Plan the lab robot's minimum-time trajectory and run the scenarios "
                    "paper-fig2, paper-fig4, paper-fig5 and paper-experiment; write one PNG "
                    "per figure and summary.json, and print the summary table.",
        epilog="example:\n  timescale paper --out paper-results",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    pa.add_argument("--out", default="paper-results", metavar="DIR",
                    help="output directory (default paper-results/)")
    r = sub.add_parser("robots", help="list the built-in and example-robot-data robots",
                       description="List robot names with their DOF and torque limits.",
                       epilog="example:\n  timescale robots",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--json", metavar="FILE|-", help="write the list as JSON")
    pl = sub.add_parser(
        "plan", help="plan the minimum-time motion along a path under torque limits",
        description="Plan the minimum-time trajectory of a robot along a path: phase-plane "
                    "method (default) or direct collocation, re-checked densely.",
        epilog=PLAN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    pl.add_argument("--robot", required=True, help="built-in name or URDF file")
    pl.add_argument("--path", required=True, help="built-in path name or CSV of waypoints")
    pl.add_argument("--method", choices=["phase-plane", "collocation"], default="phase-plane")
    pl.add_argument("--grid", type=int, help="number of cells (default 1000 phase-plane, "
                                             "400 collocation; at most "
                                             f"{MAX_GRID['phase-plane']} and "
                                             f"{MAX_GRID['collocation']})")
    pl.add_argument("--torque-scale", type=float, default=1.0,
                    help="factor on the torque limits (default 1)")
    pl.add_argument("--velocity-limits", dest="velocity", action="store_true", default=True,
                    help="respect the joint velocity limits (default)")
    pl.add_argument("--no-velocity-limits", dest="velocity", action="store_false",
                    help="ignore the joint velocity limits")
    pl.add_argument("--acceleration-limits", metavar="A1,...,An",
                    help="joint acceleration limits, one per joint (rad/s^2 or m/s^2)")
    pl.add_argument("--start-speed", metavar="SD|max", default="0",
                    help="path speed s' at the start, 1/s, or 'max': as fast as the limits "
                         "allow (default 0, at rest)")
    pl.add_argument("--end-speed", metavar="SD|max", default="0",
                    help="path speed s' at the end, 1/s, or 'max': a free end, arriving as "
                         "fast as the limits allow (default 0, at rest)")
    pl.add_argument("--tool-speed", type=float, metavar="V",
                    help="also limit the Cartesian speed of a tool point to V m/s "
                         "(the last joint's frame origin, or --tool-joint/--tool-offset)")
    pl.add_argument("--tool-joint", metavar="JOINT", help="the tool point's joint frame")
    pl.add_argument("--tool-offset", metavar="X,Y,Z",
                    help="the tool point in that frame, m (default 0,0,0)")
    pl.add_argument("--out", metavar="FILE.npz|FILE.csv", help="write the trajectory")
    pl.add_argument("--dt", type=float, default=0.001,
                    help="time step of --out FILE.csv rows, s (default 0.001; at most "
                         f"{TRAJECTORY_CSV_MAX_ROWS} rows)")
    pl.add_argument("--plot", metavar="FILE.png", help="write Figure 3 (phase plane, torques)")
    pl.add_argument("--json", metavar="FILE|-", help="write the report as JSON ('-': stdout)")
    sm = sub.add_parser(
        "simulate", help="run a scenario: plan, then the closed loop with on-line time scaling",
        description="Run a scenario (TOML, see models/): plan the nominal trajectory with the "
                    "nominal model, execute it on the true plant in closed loop (generated C), "
                    "report path error, traversal time and saturation.",
        epilog="examples:\n  timescale simulate paper-fig5 --json -\n"
               "  timescale simulate paper-fig4 --plot fig4.png\n"
               "  timescale simulate ur5-payload --algorithm nominal --out run.npz",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sm.add_argument("scenario", help="scenario name in models/ or a TOML file")
    sm.add_argument("--algorithm", choices=["nominal", "alg1", "alg2", "alg3"],
                    help="override the scenario's secondary loop")
    sm.add_argument("--json", metavar="FILE|-", help="write the metrics as JSON ('-': stdout)")
    sm.add_argument("--plot", metavar="FILE.png", help="write the paper's panels")
    sm.add_argument("--out", metavar="FILE.npz", help="write the traces")
    pr = sub.add_parser(
        "project", help="project a robot's dynamics onto a path: a1..a4(s) of eq. (2)",
        description="Evaluate a1..a4(s) of a1 s'' + a2 s'^2 + a3 s' + a4 = tau on a grid of s.",
        epilog="example:\n  timescale project --robot ur5 --path ur5-demo --grid 5 --json -",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    pr.add_argument("--robot", required=True, help="built-in name (lab2, ur5, ...) or URDF file")
    pr.add_argument("--path", required=True,
                    help="built-in path name (paper-ellipse, ur5-demo, ...) or CSV of waypoints")
    pr.add_argument("--grid", type=int, default=11, help="number of grid points (default 11, "
                                                         f"at most {PROJECT_MAX_POINTS})")
    pr.add_argument("--out", metavar="FILE.csv",
                    help="write s, q, dq, ddq, a1..a4 per grid point as CSV")
    pr.add_argument("--json", metavar="FILE|-", help="write a summary as JSON ('-': stdout)")
    sw = sub.add_parser(
        "sweep", help="run a robustness sweep on Dask: thousands of closed-loop runs, Parquet",
        description="Run every case of a sweep spec (a base scenario and the axes it varies "
                    "along: mass, payload, friction, limits, noise, delay, algorithm, gains, "
                    "loop constants) on Dask distributed - a local cluster of processes by "
                    "default, or a running scheduler - one compiled closed loop for every "
                    "plant.  Results: OUT/results/ (Parquet, one row per case, written as "
                    "batches finish), summary.md and one PNG per axis.",
        epilog=SWEEP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sw.add_argument("spec", metavar="SPEC", help="sweep spec name or TOML file")
    sw.add_argument("--out", metavar="DIR", help="output folder (default sweep-<name>/)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="a running Dask scheduler (default: a local cluster)")
    sw.add_argument("--workers", type=int, metavar="N",
                    help="local worker processes (default: the number of cores)")
    sw.add_argument("--resume", action="store_true",
                    help="finish the sweep in --out: skip the cases already written")
    sw.add_argument("--no-plots", action="store_true",
                    help="write no PNG plots (summary.md is still written)")
    sw.add_argument("--json", metavar="FILE|-", help="write the outcome as JSON ('-': stdout)")
    ex = sub.add_parser(
        "export-c", help="write a plan's on-line time scaling as self-contained C99",
        description="Write timescale_online.c/.h for a saved plan: the primary controller, the "
                    "on-line bounds (eqs. 10-13) and the secondary loop (Algorithm 2 by "
                    "default) with the plan's path and profile as data; no CasADi, no "
                    "allocation (interface: ts_init, ts_step; see the header).",
        epilog="example:\n  timescale plan --robot lab2 --path paper-ellipse --out plan.npz\n"
               "  timescale export-c plan.npz --out online/ --kp 81 --kv 18 --dt 0.01",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ex.add_argument("plan", metavar="PLAN.npz", help="a plan written by timescale plan --out")
    ex.add_argument("--out", required=True, metavar="DIR", help="folder for the two files")
    ex.add_argument("--controller", choices=["computed-torque", "feedforward-pd"],
                    default="computed-torque")
    ex.add_argument("--kp", metavar="KP[,..]",
                    help="proportional gain(s), one or one per joint; required: no default "
                         "suits every robot (lab2's scenarios use 81, the ur5's 2500)")
    ex.add_argument("--kv", metavar="KV[,..]",
                    help="derivative gain(s), required (lab2's scenarios: 18, the ur5's 100)")
    ex.add_argument("--algorithm", choices=["nominal", "alg1", "alg2", "alg3"], default="alg2",
                    help="alg3: Algorithm 2 with the controller's model as data, which "
                         "ts_set_model replaces, and Algorithm 3's estimator and re-planner "
                         "beside it (ts_estimator_feed, ts_estimate_model, ts_replan)")
    est = ex.add_argument_group("Algorithm 3's estimator and re-planner (with --algorithm "
                                "alg3; the [adaptation] keys of a scenario)")
    est.add_argument("--payload-max", type=float, metavar="KG",
                     help="estimate a payload on the last link up to this mass (default 0: "
                          "none)")
    est.add_argument("--payload-radius", type=float, metavar="M",
                     help="its centre of mass within this distance of the last joint's "
                          "frame (default 0.2 m)")
    est.add_argument("--scales", action=argparse.BooleanOptionalAction, default=None,
                     help="an inertia scale per link (default on)")
    est.add_argument("--friction", action=argparse.BooleanOptionalAction, default=None,
                     help="an added viscous friction per joint (default on)")
    est.add_argument("--noise-std", type=float, metavar="NM",
                     help="the torque noise the estimator expects (default 0.05 N m)")
    est.add_argument("--headroom", type=float, metavar="F",
                     help="the re-planner's factor on the torque limits, in (0, 1] "
                          "(default 0.995: room for Algorithm 2 under it)")
    ex.add_argument("--alpha", type=float, default=20.0)
    ex.add_argument("--beta", type=float, default=1.0)
    ex.add_argument("--k", type=float, default=4.0)
    ex.add_argument("--a", type=float, default=0.05)
    ex.add_argument("--conflict", choices=["pareto", "paper"], default="pareto")
    ex.add_argument("--dt", type=float, default=0.001,
                    help="the sample period the end snap is sized for, s (the step takes dt "
                         "at run time)")
    ex.add_argument("--json", metavar="FILE|-", help="write what was written as JSON")
    return p
