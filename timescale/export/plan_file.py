"""A plan saved by ``timescale plan --out`` (``.npz``) made ready for ``export-c``: its
sampled loop with the robot and path rebuilt and checked against the saved motion
(:func:`config_from_file`), and for Algorithm 3 the nominal constraints and grid the
re-planner re-uses (:func:`replan_from_file`) and everything
:func:`timescale.export.step.export_c` takes (:func:`adaptive_export`).

A plan file is read as it is, never repaired: :func:`checked_plan` refuses (exit 2, the
value named) whatever is not what ``plan()`` wrote - arrays not finite or of other
shapes, metadata of other types, joint counts that disagree, a profile that does not span
the path, a joint table that the rebuilt robot, path and profile do not reproduce.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TimescaleError
from ..online.estimation import RecursiveEstimator
from ..planning.profile import short_repr
from ..planning.trajectory import PLAN_FILE_HINT
from ..simulation.loop_config import LoopConfig
from ..tolerances import PLAN_FILE_TOLERANCE
from .plan_checks import (
    check_arrays,
    check_grid_nodes,
    check_limits,
    check_metadata,
    check_table,
    check_tool_speeds,
    grid_entry,
    limits_entry,
    numbers,
    table_of,
)


def config_from_file(file: str | Path, controller: str, gains: Any, loop: Any,
                     dt: float) -> LoopConfig:
    """The sampled loop of a plan saved as ``.npz`` (``timescale plan --out``): its robot
    (by name, with the saved torque limits and friction) and path rebuilt, the plan checked
    against them (:func:`checked_plan`), the saved profile itself."""
    import warnings

    from ..online.reference_profile import ReferenceProfile
    from ..tolerances import END_REST_SPEED

    traj, robot, path = checked_plan(file)
    arrival = traj.arrival_speed()
    if arrival > END_REST_SPEED:
        warnings.warn(f"the plan arrives with the joints moving (up to {arrival:.3g} per s: "
                      "its end speed is not 0): at the end the exported step's reference "
                      "rests at TS_SF and its torque brakes the robot there, beyond the "
                      "limits (the header's TS_ARRIVED): stop it your own way",
                      RuntimeWarning, stacklevel=2)
    gains_obj = gains(robot.n) if callable(gains) else gains
    return LoopConfig(robot, robot, path, ReferenceProfile(traj.profile, True), controller,
                      gains_obj, loop, mode="sampled", dt=dt, name=Path(file).stem)


def checked_plan(file: str | Path) -> tuple[Any, Any, Any]:
    """The plan saved as ``.npz`` (a :class:`~timescale.planning.trajectory.NominalTrajectory`,
    its arrays checked as it loads), its robot and its path rebuilt from the metadata, and
    everything checked against everything else, so that what export-c writes is the plan
    that was made: the metadata of the types ``plan()`` writes; one joint count in the
    torque limits, friction, waypoints, joint table, robot and path; the profile spanning
    the path's interval; and the joint table recomputed from the robot, path and profile
    (:func:`check_table`).  A plan without a joint table is refused: ``plan()`` always
    saves one, and without it an edited waypoint or robot would go unnoticed.  Anything
    else is a :class:`TimescaleError` (exit 2) naming the value."""
    from ..planning.trajectory import NominalTrajectory

    name = repr(str(file))
    if Path(file).suffix.lower() == ".csv":   # a table of samples, without the profile
        raise TimescaleError(f"{name} is a trajectory sampled in time (.csv): expected the "
                             ".npz plan, which holds the profile the exported C follows",
                             hint="plan again with --out FILE.npz")
    traj = NominalTrajectory.load(file)
    meta = traj.metadata
    check_arrays(Path(file))
    try:
        robot, path = _rebuilt(meta)
        _check_plan(traj, robot, path)
    except TimescaleError as exc:
        raise type(exc)(f"{name}: {exc}", hint=exc.hint or PLAN_FILE_HINT) from None
    return traj, robot, path


def _rebuilt(meta: dict[str, Any]) -> tuple[Any, Any]:
    """The robot and path a plan's metadata names, with its joint count checked."""
    from ..path.paths import ANALYTIC_PATHS, load_path, path_names, spline_path
    from ..robot.load import load_robot, robot_names

    for key in ("robot", "path"):
        if not isinstance(meta.get(key), str) or not meta[key]:
            raise TimescaleError(f"metadata {key} = {short_repr(meta.get(key))}: expected the "
                                 f"{key}'s name (text)")
    limits = numbers(meta, "robot_torque_limits", positive=True)
    damping = numbers(meta, "robot_damping")
    n = len(limits)
    if len(damping) != n:
        raise TimescaleError(f"metadata robot_damping has {len(damping)} values, "
                             f"robot_torque_limits {n}: expected one per joint")
    source = meta.get("robot_source")
    if source is not None and not isinstance(source, str):
        raise TimescaleError(f"metadata robot_source = {short_repr(source)}: expected the file "
                             "the robot was loaded from (text) or null")
    # a built-in or example robot by its name (the example loader locks Panda's fingers,
    # which its URDF alone does not); another URDF from the file it was planned from
    by_name = meta["robot"] in robot_names() or not str(source or "").endswith(".urdf")
    if by_name:
        robot = load_robot(meta["robot"])
        if robot.n != n:
            raise TimescaleError(f"robot {robot.name!r} has {robot.n} joints, the plan "
                                 f"{n} (its torque limits and friction): expected the robot "
                                 "it was planned for")
        robot = robot.with_torque_limits(limits).with_friction(damping)
    else:  # with the limits it was planned under (a URDF may have none of its own)
        robot = load_robot(source, torque_limits=limits, damping=damping)
    waypoints = meta.get("waypoints")
    if meta["path"] in ANALYTIC_PATHS:
        path = load_path(meta["path"])
    elif waypoints is not None:
        wp = table_of(waypoints, "metadata waypoints")
        if wp.shape[1] != n:
            raise TimescaleError(f"metadata waypoints have {wp.shape[1]} columns: expected "
                                 f"{n}, one per joint of the plan")
        path = spline_path(wp, name=meta["path"])
        if meta["path"] in path_names():   # a shipped path's name: its waypoints
            shipped = load_path(meta["path"]).waypoints
            if shipped.shape != wp.shape or not np.array_equal(shipped, wp):
                raise TimescaleError(f"metadata path = {meta['path']!r}, a shipped path, but "
                                     "its waypoints are not that path's: expected the name "
                                     "of the path it was planned along")
    else:
        raise TimescaleError(f"path {meta['path']!r} is neither built in nor saved with its "
                             "waypoints")
    if path.dim != n:
        raise TimescaleError(f"path {path.name!r} moves {path.dim} joints, the plan {n}: "
                             "expected the path it was planned along")
    return robot, path


def _check_plan(traj: Any, robot: Any, path: Any) -> None:
    """The profile spans the path's interval (as does the metadata's ``path_interval``),
    the metadata's other entries have ``plan()``'s types, and the joint table holds."""
    prof, meta = traj.profile, traj.metadata
    slack = PLAN_FILE_TOLERANCE * (1.0 + abs(path.sf))
    if abs(prof.s0 - path.s0) > slack or abs(prof.sf - path.sf) > slack:
        raise TimescaleError(f"the profile spans s in [{prof.s0!r}, {prof.sf!r}], the path "
                             f"{path.name!r} [{path.s0!r}, {path.sf!r}]: expected the "
                             "profile to cover the path's interval, end to end")
    interval = meta.get("path_interval")
    if interval is not None and (table_of([interval], "metadata path_interval").shape != (1, 2)
                                 or np.abs(np.subtract(interval, [path.s0, path.sf])).max()
                                 > slack):
        raise TimescaleError(f"metadata path_interval = {short_repr(interval)}: expected the "
                             f"path's [{path.s0!r}, {path.sf!r}]")
    if traj.joint_table is None:
        raise TimescaleError("no joint_table: expected the rows s, q, qd, qdd, tau that "
                             "'timescale plan --out' saves, against which the path and "
                             "robot rebuilt from the metadata are checked")
    limits = check_metadata(meta, robot, path, prof)
    motion = check_table(traj.joint_table, robot, path, prof)
    certified = meta["method"] == "phase-plane"
    check_limits(motion, robot, limits, meta["torque_limits"], certified)
    check_tool_speeds(meta["extra_constraints"], traj.joint_table[:, 0], motion, robot,
                       path, certified)


def adaptive_export(file: str | Path, cfg: LoopConfig, adaptation: Any
                    ) -> tuple[LoopConfig, RecursiveEstimator, tuple[Any, int, float]]:
    """What :func:`export_c` takes for Algorithm 3 from a plan saved as ``.npz`` and its
    loop ``cfg`` (:func:`config_from_file`, Algorithm 2 with computed torque): ``cfg``
    with its model as data and room for a re-plan, the estimator of ``adaptation``
    (:class:`~timescale.simulation.adaptive.Adaptation`) at ``cfg.dt`` with the torque held
    over each sample (the exported step is a digital controller), and the re-planner's
    ``(constraints, grid, headroom)``::

        cfg = config_from_file("plan.npz", "computed-torque", gains, SecondaryLoop("alg2"), dt)
        cfg, estimator, replan = adaptive_export("plan.npz", cfg, Adaptation(payload_max=10))
        export_c(cfg, "out/", estimator, replan)
    """
    from ..simulation.adaptive import adaptive_config

    constraints, grid = replan_from_file(file, cfg)
    cfg = adaptive_config(cfg, grid)
    return (cfg, adaptation.estimator(cfg.model, cfg.dt, held_torque=True),
            (constraints, grid, adaptation.headroom))


def replan_from_file(file: str | Path, cfg: LoopConfig) -> tuple[Any, int]:
    """The nominal plan's constraints and grid, from a plan saved as ``.npz``, for the
    exported re-planner: the limits it was planned under (its metadata, of the types
    :class:`~timescale.planning.constraints.Limits` takes), on ``cfg``'s robot and path
    (:func:`config_from_file`)."""
    from ..planning.constraints import Limits, PathConstraints
    from ..planning.trajectory import NominalTrajectory
    from ..projection import project

    traj = NominalTrajectory.load(file)
    meta = traj.metadata
    name = repr(str(file))
    for key in ("limits", "grid"):
        if key not in meta:
            raise TimescaleError(f"{name} holds no {key!r}: plan it again with this version "
                                 "of timescale to export its re-planner")
    try:
        extra = meta.get("extra_constraints") or []
        if not isinstance(extra, list):
            raise TimescaleError(f"metadata extra_constraints = {short_repr(extra)}: expected a "
                                 "JSON list")
        if extra:
            kinds = ", ".join(repr(e.get("kind") if isinstance(e, dict) else e) for e in extra)
            raise TimescaleError(f"it was planned with {kinds} limits, which the exported "
                                 "re-planner does not hold: export it with --algorithm alg2, "
                                 "or plan it without them")
        limits, grid = limits_entry(meta["limits"], cfg.n), grid_entry(meta)
        constraints = PathConstraints(project(cfg.model, cfg.path), Limits(**limits))
        check_grid_nodes(constraints, grid, traj.profile)
    except TimescaleError as exc:
        raise TimescaleError(f"{name}: {exc}", hint=exc.hint or PLAN_FILE_HINT) from None
    return constraints, grid

