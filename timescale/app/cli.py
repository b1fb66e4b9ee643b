"""The ``timescale`` command line.

Subcommands import CasADi and Pinocchio only when they run, so ``timescale
--help`` stays fast.  A failure prints one line on stderr, ``error: ...; hint: ...``
(the traceback too with ``--debug``), and exits with 2 for bad input, 3 when no
trajectory satisfies the limits, 1 when a solver, the compiler or timescale itself
failed (:mod:`timescale.errors`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .parser import _parser
from .tables import _report, _write_json, project_lines, simulate_lines


def _cmd_robots(args: argparse.Namespace) -> int:
    from ..robot.builtin import BUILTIN_ROBOTS, load_builtin_robot
    from ..robot.urdf import describe_example_robots

    rows = [{"name": n, "dof": (r := load_builtin_robot(n)).n,
             "torque_limits": r.torque_limits.tolist()} for n in BUILTIN_ROBOTS]
    rows += describe_example_robots()
    if args.json:
        _write_json(rows, args.json)
        return 0
    print(f"{'robot':<10} {'dof':>3}  torque limits")
    for row in rows:
        limits = ", ".join(f"{t:g}" for t in row["torque_limits"] or [])
        print(f"{row['name']:<10} {row['dof'] or '-':>3}  {limits or row.get('error', '')}")
    return 0


def _cmd_project(args: argparse.Namespace) -> int:
    import numpy as np

    from ..bounds import PROJECT_MAX_POINTS
    from ..errors import TimescaleError
    from ..path.paths import load_path
    from ..projection import project
    from ..robot.load import load_robot

    if not 2 <= args.grid <= PROJECT_MAX_POINTS:
        raise TimescaleError(f"--grid {args.grid}: expected an integer from 2 to "
                             f"{PROJECT_MAX_POINTS} (timescale.bounds.PROJECT_MAX_POINTS)")
    _check_outputs(args, (".csv",))
    robot, path = load_robot(args.robot), load_path(args.path)
    proj = project(robot, path)
    sample = proj.sample(path.grid(args.grid))
    n = robot.n
    if args.out:
        from ..planning.trajectory import csv_header_name

        joints = [csv_header_name(j) for j in robot.joint_names]
        cols = ["s"] + [f"{name}[{j}]" for name in ("q", "dq", "ddq", "a1", "a2", "a3", "a4")
                        for j in joints]
        data = np.column_stack([sample.s, sample.q, sample.dq, sample.ddq, sample.a1,
                                sample.a2, sample.a3, sample.a4])
        try:
            np.savetxt(args.out, data, delimiter=",", header=",".join(cols), comments="")
        except OSError as exc:
            raise TimescaleError(f"--out {args.out!r}: cannot write: {exc.strerror}") from exc
    summary = {
        "robot": robot.name, "path": path.name, "dof": n, "grid": args.grid,
        "s0": path.s0, "sf": path.sf, "joints": list(robot.joint_names),
        "joint_units": list(robot.joint_units),
        "torque_limits": robot.torque_limits.tolist(),
        **{f"max_abs_{a}": np.abs(getattr(sample, a)).max(axis=0).tolist()
           for a in ("a1", "a2", "a3", "a4")},
        "static_torque_ratio": float(np.max(np.abs(sample.a4) / robot.torque_limits)),
    }
    lines = project_lines(robot, path, sample, summary["static_torque_ratio"])
    return _report(args, summary, lines, [args.out] if args.out else [])


def _check_outputs(args: argparse.Namespace, out_suffixes: tuple[str, ...]) -> None:
    """--out and --plot must name files of the kinds we write, and --json (a file) a
    place that can be written: checked before any work."""
    from ..errors import TimescaleError

    for option, target, suffixes in (("--out", args.out, out_suffixes),
                                     ("--plot", getattr(args, "plot", None),
                                      (".png", ".pdf", ".svg"))):
        if target is not None and not target.lower().endswith(suffixes):
            raise TimescaleError(f"{option} {target!r}: expected a file name ending in "
                                 f"{' or '.join(suffixes)}")
    _check_json(args)
    _check_distinct(args)


def _check_distinct(args: argparse.Namespace) -> None:
    """The files one command writes are distinct (``--json F --out F`` wrote the report
    over the trajectory): checked before any work."""
    import os

    from ..errors import TimescaleError

    out = getattr(args, "out", None)
    targets = [("--out", out), ("--plot", getattr(args, "plot", None)),
               ("--json", None if getattr(args, "json", None) == "-" else args.json)]
    if out is not None and out.lower().endswith(".csv"):
        targets.append(("--out's metadata", f"{out}.json"))
    seen: dict[str, str] = {}
    for option, target in targets:
        if target is None:
            continue
        key = os.path.realpath(target)
        if key in seen:
            raise TimescaleError(f"{option} {target!r} is the file {seen[key]} writes too: "
                                 "expected a file of its own")
        seen[key] = option
    # nor a file it reads (plan --path in.csv --out in.csv wrote over the waypoints)
    for option in ("path", "robot", "scenario", "spec", "plan"):
        given = getattr(args, option, None)
        if isinstance(given, str) and os.path.isfile(given):
            key = os.path.realpath(given)
            if key in seen:
                name = option if option in ("scenario", "spec", "plan") else f"--{option}"
                raise TimescaleError(f"{seen[key]} {given!r} is the file {name} reads: "
                                     "expected another file to write")


def _check_json(args: argparse.Namespace) -> None:
    """--json naming a file: a place that can be written, checked before any work."""
    from pathlib import Path

    if getattr(args, "json", None) not in (None, "-"):
        _check_writable("--json", Path(args.json), folder=False)


def _check_writable(option: str, target, folder: bool) -> None:
    """Refuse, before any work, an output that cannot be written: a folder option naming
    a file, or a place under no writable existing folder."""
    import os

    from ..errors import TimescaleError

    if folder and target.exists() and not target.is_dir():
        raise TimescaleError(f"{option} {str(target)!r} is a file: expected a folder")
    if not folder and target.is_dir():
        raise TimescaleError(f"{option} {str(target)!r} is a folder: expected a file name")
    base = target if folder else target.parent
    while not base.exists():
        if not folder:
            raise TimescaleError(f"{option} {str(target)!r}: the folder {str(base)!r} does "
                                 "not exist")
        base = base.parent
    if not (base.is_dir() and os.access(base, os.W_OK)):
        raise TimescaleError(f"{option} {str(target)!r}: {str(base)!r} is not a writable "
                             "folder")


def _ratio(value: float | None) -> str:
    return "(no limit)" if value is None else f"{value:.9f}"


def _parse_floats(text: str, what: str) -> list[float]:
    from ..errors import TimescaleError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exc:
        raise TimescaleError(f"{what} {text!r}: expected comma-separated numbers") from exc
    return values


def _parse_speed(text: str, what: str) -> float | str:
    """A path speed option: ``max`` or a finite number >= 0 (1/s)."""
    import math

    from ..errors import TimescaleError
    from ..planning.constraints import FREE_SPEED

    if text.strip().lower() == FREE_SPEED:
        return FREE_SPEED
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise TimescaleError(f"{what} {text!r}: expected a path speed >= 0 (1/s) or "
                             f"{FREE_SPEED!r} (as fast as the limits allow)")
    return value


def _cmd_plan(args: argparse.Namespace) -> int:
    import math

    from ..errors import TimescaleError
    from ..path.paths import load_path
    from ..planning.constraints import Limits
    from ..planning.planner import checked_grid, plan
    from ..robot.load import load_robot

    acc = None
    if args.acceleration_limits is not None:
        acc = _parse_floats(args.acceleration_limits, "--acceleration-limits")
    checked_grid(args.method, args.grid, "--grid")     # before anything is loaded
    if not (math.isfinite(args.dt) and args.dt > 0):
        raise TimescaleError(f"--dt {args.dt}: expected a finite time step > 0 (s)")
    _check_outputs(args, (".npz", ".csv"))
    robot, path = load_robot(args.robot), load_path(args.path)
    speeds = {what: _parse_speed(getattr(args, what), "--" + what.replace("_", "-"))
              for what in ("start_speed", "end_speed")}
    limits = Limits(torque_scale=args.torque_scale, velocity=args.velocity, acceleration=acc,
                    **speeds)
    extra = []
    if args.tool_speed is None and (args.tool_joint or args.tool_offset):
        raise TimescaleError("--tool-joint and --tool-offset place the point whose speed "
                             "--tool-speed limits: give --tool-speed V too")
    if args.tool_speed is not None:
        from ..planning.constraint_kinds import ToolSpeed

        offset = _parse_floats(args.tool_offset or "0,0,0", "--tool-offset")
        extra.append(ToolSpeed(robot, args.tool_speed, joint=args.tool_joint, offset=offset))
    result = plan(robot, path, limits, method=args.method, grid=args.grid,
                  extra_constraints=extra)
    files = result.trajectory.save(args.out, dt=args.dt) if args.out else []
    if args.plot:
        from .plotting import plot_plan

        plot_plan(result, args.plot)
        files.append(args.plot)
    lines = [f"{robot.name} along {path.name} ({result.method}, {result.grid} cells): "
             f"traversal time {result.traversal_time:.6f} s, planned in "
             f"{result.solve_time * 1e3:.1f} ms ({result.total_time * 1e3:.1f} ms with "
             f"projection and re-check)",
             f"dense re-check on {result.check.points} points: max |tau|/tau_max = "
             f"{result.check.max_torque_ratio:.9f} (joint {result.check.worst_torque_joint} "
             f"at s = {result.check.worst_torque_s:.4g}), joint velocity "
             f"{_ratio(result.check.max_velocity_ratio)}, acceleration "
             f"{_ratio(result.check.max_acceleration_ratio)}"]
    lines += [f"  {label}: max ratio {value:.9f}" for label, value in result.check.others.items()]
    backoff = result.profile.info.get("backoff")
    if backoff and backoff["rounds"]:
        lines.append(f"admissible between grid points: {backoff['cells']} cells backed off in "
                     f"{backoff['rounds']} rounds (largest margin {backoff['max_margin']:.2g}), "
                     f"costing {backoff['time_cost'] * 1e3:.3g} ms "
                     f"({backoff['relative_time_cost'] * 100:.2g} %)")
    lines += [f"  switch point s = {p.s:.6g}, sdot = {p.sdot:.6g} ({p.kind})"
              for p in result.profile.switch_points]
    for w in result.warnings:   # on stderr, where every warning goes (README)
        print(f"warning: {w}", file=sys.stderr)
    summary = {**result.summary(), "joints": list(robot.joint_names),
               "joint_units": list(robot.joint_units)}
    return _report(args, summary, lines, files)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ..simulation.run import simulate
    from ..simulation.scenario import load_scenario

    _check_outputs(args, (".npz",))
    result = simulate(load_scenario(args.scenario), args.algorithm)
    files = []
    if args.out:
        result.save(args.out)
        files.append(args.out)
    if args.plot:
        from .plotting import plot_run

        plot_run(result, args.plot)
        files.append(args.plot)
    summary, m = result.summary(), result.metrics
    for warning in m.get("adaptation", {}).get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)
    lines = simulate_lines(result, summary, args.json)
    return _report(args, summary, lines, files)


def _cmd_export_c(args: argparse.Namespace) -> int:
    from ..errors import TimescaleError
    from ..export.plan_file import config_from_file
    from ..export.step import export_c
    from ..online.controllers import Gains
    from ..online.scaling import SecondaryLoop

    def numbers(text: str | None, what: str) -> list[float] | None:
        try:
            return None if text is None else [float(v) for v in text.split(",")]
        except ValueError:
            raise TimescaleError(f"--{what} {text!r}: expected numbers separated by "
                                 "commas") from None
    kp, kv = numbers(args.kp, "kp"), numbers(args.kv, "kv")
    adaptive = args.algorithm == "alg3"
    loop = SecondaryLoop("alg2" if adaptive else args.algorithm, args.alpha, args.beta, args.k,
                         args.a, args.conflict)
    cfg = config_from_file(args.plan, args.controller,   # (the plan is read first)
                           lambda n: Gains.required(kp, kv, n, ("--kp", "--kv")), loop, args.dt)
    duration = cfg.profile.profile.traversal_time
    if not args.dt <= duration:   # a sample longer than the motion (1e308 was exit 1)
        raise TimescaleError(f"--dt {args.dt!r}: expected a sample period > 0 and at most the "
                             f"plan's duration, {duration:.6g} s")
    keys = {"payload_max": args.payload_max, "payload_radius": args.payload_radius,
            "scales": args.scales, "friction": args.friction, "noise_std": args.noise_std,
            "headroom": args.headroom}
    given = {k: v for k, v in keys.items() if v is not None}
    estimator = replan = None
    if given and not adaptive:
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        raise TimescaleError(f"{flags}: Algorithm 3's settings need --algorithm alg3")
    if args.payload_radius is not None and not (args.payload_max or 0) > 0:
        raise TimescaleError(f"--payload-radius {args.payload_radius!r}: bounds a payload, "
                             "expected with --payload-max KG > 0")
    if adaptive:
        from ..export.plan_file import adaptive_export
        from ..simulation.adaptive import Adaptation

        if args.controller != "computed-torque":
            raise TimescaleError("--algorithm alg3 adapts the computed-torque controller, "
                                 f"not {args.controller!r}")
        try:
            adaptation = Adaptation(**given)
        except TimescaleError as exc:  # name the flag, not the [adaptation] key
            text = str(exc)
            for k in given:
                text = text.replace(f"adaptation {k} =", f"--{k.replace('_', '-')}")
            raise TimescaleError(text) from None
        cfg, estimator, replan = adaptive_export(args.plan, cfg, adaptation)
    written = export_c(cfg, args.out, estimator, replan)
    return _report(args, written, [f"wrote {written['source']} and {written['header']} "
                                   f"({written['parameters']} doubles of plan data, "
                                   f"{written['work_doubles']} of work)"])


def _cmd_sweep(args: argparse.Namespace) -> int:
    import os
    from pathlib import Path

    from ..bounds import SWEEP_MAX_WORKERS_PER_CORE
    from ..errors import TimescaleError
    from ..sweeps.campaign import META_FILE, results_dir, run_sweep
    from ..sweeps.report import write_report
    from ..sweeps.spec import load_sweep_spec

    cores = os.cpu_count() or 1
    if args.workers is not None and not 1 <= args.workers <= SWEEP_MAX_WORKERS_PER_CORE * cores:
        raise TimescaleError(f"--workers {args.workers}: expected an integer from 1 to "
                             f"{SWEEP_MAX_WORKERS_PER_CORE * cores} ({cores} cores here, at "
                             "most timescale.bounds.SWEEP_MAX_WORKERS_PER_CORE each)",
                             hint="a cluster of many machines: --scheduler ADDRESS")
    if args.workers is not None and args.scheduler:
        raise TimescaleError("--workers sizes the local cluster: with --scheduler the "
                             "cluster's own workers run the sweep")
    spec = load_sweep_spec(args.spec)          # every key checked before any work starts
    out = Path(args.out or f"sweep-{spec.name}")
    _check_writable("--out", out, folder=True)
    _check_json(args)
    try:
        outcome = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers,
                            resume=args.resume, progress=args.json != "-")
    except KeyboardInterrupt:
        print(f"error: interrupted; the batches finished so far are in {out}/results/: "
              "run the same command with --resume to finish", file=sys.stderr)
        return 130
    text, files = write_report(spec, out, plots=not args.no_plots)
    summary = {"spec": spec.name, "out": str(outcome.out), "cases": outcome.total,
               "ran": outcome.ran, "skipped": outcome.skipped,
               "unfinished": outcome.unfinished, "workers": outcome.workers,
               "wall_time": outcome.wall_time}
    lines = [f"sweep {spec.name}: {outcome.ran} cases run, {outcome.skipped} already done, "
             f"{outcome.workers} workers, {outcome.wall_time:.1f} s", text]
    return _report(args, summary, lines, [results_dir(outcome.out),
                                          Path(outcome.out) / META_FILE, *files])


def _cmd_paper(args: argparse.Namespace) -> int:
    from .paper import format_table, run_paper

    summary = run_paper(args.out)
    print(format_table(summary))
    print(f"done in {summary['wall_time']:.1f} s")
    print("\n".join(f"wrote {f}" for f in summary["files"]))
    return 0


COMMANDS = {"paper": _cmd_paper, "robots": _cmd_robots, "plan": _cmd_plan,
            "simulate": _cmd_simulate, "project": _cmd_project, "export-c": _cmd_export_c,
            "sweep": _cmd_sweep}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``timescale`` console script; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    import warnings

    def one_line(message, category, filename, lineno, line=None):
        return "warning: " + " ".join(str(message).split()) + "\n"  # a library's lines joined
    warnings.formatwarning = one_line   # a warning is one line too, as an error is
    try:
        _no_empty_values(args)
        return COMMANDS[args.command](args)
    except BrokenPipeError:  # the reader went away (``| head``): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # one line (and the traceback only with --debug)
        return _failed(exc, args.command, args.debug)


def _no_empty_values(args: argparse.Namespace) -> None:
    """argparse drops a value ``--`` (``--start-speed=--``) and hands the option an empty
    list, where every option of ours takes one value: refused, naming the option."""
    from ..errors import TimescaleError

    for dest, value in vars(args).items():
        if isinstance(value, list) and not value:
            raise TimescaleError(f"--{dest.replace('_', '-')} '--': expected a value")


def _failed(exc: Exception, command: str, debug: bool) -> int:
    """Report ``exc`` on one ``error:`` line with a hint; its exit status (module doc)."""
    from ..errors import TimescaleError

    if debug:
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
    if isinstance(exc, TimescaleError):
        hint = exc.hint or f"see 'timescale {command} --help'"
        print(f"error: {exc}; hint: {hint}", file=sys.stderr)
        return exc.exit_code
    print(f"error: internal error ({type(exc).__name__}: {exc}); hint: this is a bug in "
          "timescale: rerun with --debug for the traceback, and report it", file=sys.stderr)
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
