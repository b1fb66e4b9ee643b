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


def config_from_file(file: str | Path, controller: str, gains: Any, loop: Any,
                     dt: float) -> LoopConfig:
    """The sampled loop of a plan saved as ``.npz`` (``timescale plan --out``): its robot
    (by name, with the saved torque limits and friction) and path rebuilt, the plan checked
    against them (:func:`checked_plan`), the saved profile itself."""
    from ..online.reference_profile import ReferenceProfile

    traj, robot, path = checked_plan(file)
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
    (:func:`_check_table`).  A plan without a joint table is refused: ``plan()`` always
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
    _check_arrays(Path(file))
    try:
        robot, path = _rebuilt(meta)
        _check_plan(traj, robot, path)
    except TimescaleError as exc:
        raise type(exc)(f"{name}: {exc}", hint=exc.hint or PLAN_FILE_HINT) from None
    return traj, robot, path


#: The arrays of a plan file, as ``NominalTrajectory.save`` writes them.
PLAN_ARRAYS = ("metadata", "profile_s", "profile_xa", "profile_xb", "profile_da",
               "profile_db", "profile_mvc_s", "profile_mvc_x", "profile_meta", "joint_table")


def _check_arrays(file: Path) -> None:
    """No array in ``file`` (read already, so a zip of ``.npy``) but :data:`PLAN_ARRAYS`."""
    import zipfile

    with zipfile.ZipFile(file) as archive:
        unknown = sorted({n.removesuffix(".npy") for n in archive.namelist()}
                         - set(PLAN_ARRAYS))
    if unknown:
        raise TimescaleError(f"{str(file)!r} holds {short_repr(', '.join(unknown))}, which "
                             f"plan() does not write: expected the arrays "
                             f"{', '.join(PLAN_ARRAYS)}", hint=PLAN_FILE_HINT)


def _rebuilt(meta: dict[str, Any]) -> tuple[Any, Any]:
    """The robot and path a plan's metadata names, with its joint count checked."""
    from ..path.paths import ANALYTIC_PATHS, load_path, spline_path
    from ..robot.load import load_robot, robot_names

    for key in ("robot", "path"):
        if not isinstance(meta.get(key), str) or not meta[key]:
            raise TimescaleError(f"metadata {key} = {short_repr(meta.get(key))}: expected the "
                                 f"{key}'s name (text)")
    limits = _numbers(meta, "robot_torque_limits", positive=True)
    damping = _numbers(meta, "robot_damping")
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
        wp = _table(waypoints, "metadata waypoints")
        if wp.shape[1] != n:
            raise TimescaleError(f"metadata waypoints have {wp.shape[1]} columns: expected "
                                 f"{n}, one per joint of the plan")
        path = spline_path(wp, name=meta["path"])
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
    if interval is not None and (_table([interval], "metadata path_interval").shape != (1, 2)
                                 or np.abs(np.subtract(interval, [path.s0, path.sf])).max()
                                 > slack):
        raise TimescaleError(f"metadata path_interval = {short_repr(interval)}: expected the "
                             f"path's [{path.s0!r}, {path.sf!r}]")
    if traj.joint_table is None:
        raise TimescaleError("no joint_table: expected the rows s, q, qd, qdd, tau that "
                             "'timescale plan --out' saves, against which the path and "
                             "robot rebuilt from the metadata are checked")
    limits = _check_metadata(meta, robot, prof)
    motion = _check_table(traj.joint_table, robot, path, prof)
    _check_limits(motion, robot, limits, meta["torque_limits"],
                  certified=meta["method"] == "phase-plane")


#: The entries of a plan's metadata, as ``plan()`` and ``NominalTrajectory.save`` write them.
PLAN_KEYS = ("robot", "robot_source", "robot_torque_limits", "robot_damping", "path",
             "path_interval", "waypoints", "limits", "torque_limits", "extra_constraints",
             "method", "grid", "versions", "joints", "joint_units")


def _check_metadata(meta: dict[str, Any], robot: Any, prof: Any) -> dict[str, Any]:
    """Every entry of :data:`PLAN_KEYS` there, nothing else, each of ``plan()``'s type and
    agreeing with the rebuilt ``robot`` (its name, joints, units; the torque limits its
    limits times the plan's scale) and the profile (the grid at most its cells); returns
    the ``limits`` entry checked (:func:`_limits`)."""
    from ..planning.constraints import FREE_SPEED

    missing = [k for k in PLAN_KEYS if k not in meta]
    unknown = sorted(set(meta) - set(PLAN_KEYS))
    if missing or unknown:
        what = (f"lacks {', '.join(missing)}" if missing else
                f"holds {short_repr(', '.join(unknown))}, which plan() does not write")
        raise TimescaleError(f"the metadata {what}: expected exactly "
                             f"{', '.join(PLAN_KEYS)}")
    if meta["robot"] != robot.name:
        raise TimescaleError(f"metadata robot = {short_repr(meta['robot'])}, but "
                             f"{short_repr(meta['robot_source'])} is robot {robot.name!r}: "
                             "expected the name of the robot it was loaded from")
    for key, want in (("joints", list(robot.joint_names)),
                      ("joint_units", list(robot.joint_units))):
        if meta[key] != want:
            raise TimescaleError(f"metadata {key} = {short_repr(meta[key])}: expected "
                                 f"{short_repr(want)}, robot {robot.name!r}'s")
    limits = _limits(meta["limits"], robot.n)
    scale = limits.get("torque_scale", 1.0)
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise TimescaleError(f"metadata limits torque_scale = {short_repr(scale)}: expected "
                             "a finite number > 0")
    for key in ("start_speed", "end_speed"):
        v = limits.get(key, 0.0)
        if v != FREE_SPEED and not (np.isfinite(v) and v >= 0):
            raise TimescaleError(f"metadata limits {key} = {short_repr(v)}: expected a "
                                 f"finite speed >= 0 (1/s) or {FREE_SPEED!r}")
    tau = _numbers(meta, "torque_limits", positive=True)
    want = robot.torque_limits * scale
    if len(tau) != robot.n or not np.allclose(tau, want, rtol=PLAN_FILE_TOLERANCE, atol=0):
        raise TimescaleError(f"metadata torque_limits = {short_repr(tau)}: expected the "
                             f"robot's {short_repr(robot.torque_limits.tolist())} times "
                             f"torque_scale {scale!r}")
    extra = meta["extra_constraints"]
    if not isinstance(extra, list) or not all(
            isinstance(e, dict) and isinstance(e.get("kind"), str) for e in extra):
        raise TimescaleError(f"metadata extra_constraints = {short_repr(extra)}: expected a "
                             "list of objects, each with its kind (text)")
    if meta["method"] not in ("phase-plane", "collocation"):
        raise TimescaleError(f"metadata method = {short_repr(meta['method'])}: expected "
                             "'phase-plane' or 'collocation'")
    if _grid(meta) > prof.s.size - 1:
        raise TimescaleError(f"metadata grid = {meta['grid']}: expected at most the "
                             f"profile's {prof.s.size - 1} cells")
    versions = meta["versions"]
    if not (isinstance(versions, dict)
            and all(isinstance(v, str) for v in versions.values())):
        raise TimescaleError(f"metadata versions = {short_repr(versions)}: expected an "
                             "object of package versions (texts)")
    return limits


def _check_limits(motion: tuple[np.ndarray, ...], robot: Any, limits: dict[str, Any],
                  torque_limits: list[float], certified: bool = True) -> None:
    """The joint table's motion ``(qd, qdd, tau)``, recomputed (:func:`_check_table`),
    within the limits the metadata states, to 1 + :data:`DENSE_CHECK_TOLERANCE` (what
    ``plan()`` certifies): torque, and velocity and acceleration where they were limited.
    A collocation plan (not ``certified`` between its nodes, which ``plan()`` warned of)
    is exported with a warning instead."""
    import warnings

    from ..tolerances import DENSE_CHECK_TOLERANCE

    qd, qdd, tau = motion
    checks = [("torque", tau, np.asarray(torque_limits))]
    if limits.get("velocity", True):
        checks.append(("velocity", qd, robot.limits.velocity))
    if limits.get("acceleration") is not None:
        checks.append(("acceleration", qdd, np.asarray(limits["acceleration"], float)))
    for what, value, bound in checks:
        ratio = np.abs(value) / bound
        k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
        if ratio[k, j] > 1 + DENSE_CHECK_TOLERANCE:
            text = (f"the motion exceeds its metadata's {what} limit of "
                    f"{robot.joint_names[j]} ({bound[j]:.6g}) by a factor {ratio[k, j]:.6g}")
            if not certified:
                warnings.warn(f"{text} (a collocation plan, not certified between its "
                              "nodes)", stacklevel=2)
                continue
            raise TimescaleError(
                f"{text}: expected a plan within its limits (to 1 + "
                f"{DENSE_CHECK_TOLERANCE:g})",
                hint="the limits in the file were edited after planning: plan it again")


def _check_table(table: np.ndarray, robot: Any, path: Any, prof: Any
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The joint table's rows ``s, q, q', q'', tau`` against the same quantities recomputed
    at its ``s``: ``q, f', f''`` from the path, ``s', s''`` from the profile, ``tau`` from
    Pinocchio's RNEA on the robot plus its viscous friction (not the planner's projection),
    each within :data:`~timescale.tolerances.PLAN_FILE_TOLERANCE` of its largest value;
    returns the recomputed ``(qd, qdd, tau)`` (K, n)."""
    import pinocchio as pin

    n = robot.n
    if table.shape[1] != 1 + 4 * n:
        raise TimescaleError(f"joint_table has {table.shape[1]} columns: expected "
                             f"{1 + 4 * n} (s, then q, qd, qdd, tau of {n} joints)")
    s = table[:, 0]
    f, fd, fdd = (np.reshape(v, (s.size, n)) for v in path(s))
    x, dx = prof.x(s)
    sd, sdd = np.sqrt(x)[:, None], 0.5 * dx[:, None]
    qd, qdd = fd * sd, fd * sdd + fdd * sd**2
    model = robot.pinocchio_model
    data = model.createData()
    qp = robot.to_pinocchio_configuration(f)
    tau = np.array([pin.rnea(model, data, qp[k], qd[k], qdd[k]) for k in range(s.size)])
    tau = tau + robot.damping * qd
    for i, (what, value) in enumerate((("q", f), ("qd", qd), ("qdd", qdd), ("tau", tau))):
        saved = table[:, 1 + i * n:1 + (i + 1) * n]
        gap = np.abs(value - saved)
        scale = max(1.0, float(np.abs(saved).max()))
        if not gap.max() <= PLAN_FILE_TOLERANCE * scale:   # NaN: refused too
            k, j = np.unravel_index(np.nanargmax(gap) if np.isfinite(gap).any() else 0,
                                    gap.shape)
            raise TimescaleError(
                f"the joint table's {what} differs from the {what} of the robot, path and "
                f"profile rebuilt from the file by {gap[k, j]:.3g} at s = {s[k]:.6g} "
                f"({robot.joint_names[j]}: saved {saved[k, j]:.6g}, rebuilt {value[k, j]:.6g}"
                f"; expected within {PLAN_FILE_TOLERANCE:g} of {scale:.3g})",
                hint="the waypoints, the profile or the robot's model changed since it was "
                     "planned (or a spline was made with other options): plan it again")
    return qd, qdd, tau


def _numbers(meta: dict[str, Any], key: str, positive: bool = False) -> list[float]:
    """``meta[key]``: a non-empty list of finite numbers (> 0, or >= 0)."""
    value = meta.get(key)
    ok = (isinstance(value, list) and value
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
    if not ok or not all(np.isfinite(v) and (v > 0 if positive else v >= 0) for v in value):
        raise TimescaleError(f"metadata {key} = {short_repr(value)}: expected a list of one "
                             f"finite number {'> 0' if positive else '>= 0'} per joint")
    return [float(v) for v in value]


def _table(value: Any, what: str) -> np.ndarray:
    """``value`` (JSON lists) as a 2-D array of finite numbers, or a clean error."""
    rows = value if isinstance(value, list) else None
    ok = (rows and all(isinstance(r, list) and r and len(r) == len(rows[0]) for r in rows)
          and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                  for r in rows for v in r))
    if not ok or not np.all(np.isfinite(np.asarray(rows, float))):
        raise TimescaleError(f"{what} = {short_repr(value)}: expected rows of finite numbers, "
                             "all of one length")
    return np.asarray(rows, float)


def _grid(meta: dict[str, Any]) -> int:
    """The metadata's ``grid``: the planner's number of cells, an integer from 1 to
    :data:`~timescale.bounds.EXPORT_MAX_GRID`."""
    from ..bounds import EXPORT_MAX_GRID

    grid = meta.get("grid")
    if not isinstance(grid, int) or isinstance(grid, bool) or not 1 <= grid <= EXPORT_MAX_GRID:
        raise TimescaleError(f"metadata grid = {short_repr(grid)}: expected the planner's number "
                             f"of cells, an integer from 1 to {EXPORT_MAX_GRID} "
                             "(timescale.bounds.EXPORT_MAX_GRID)")
    return grid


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

    meta = NominalTrajectory.load(file).metadata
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
        limits, grid = _limits(meta["limits"], cfg.n), _grid(meta)
    except TimescaleError as exc:
        raise TimescaleError(f"{name}: {exc}", hint=exc.hint or PLAN_FILE_HINT) from None
    return PathConstraints(project(cfg.model, cfg.path), Limits(**limits)), grid


def _limits(value: Any, n: int) -> dict[str, Any]:
    """The metadata's ``limits`` (``Limits.as_dict()``), its entries of the types
    :class:`~timescale.planning.constraints.Limits` takes (``n``: the joint count)."""
    import dataclasses

    from ..planning.constraints import FREE_SPEED, Limits

    keys = [f.name for f in dataclasses.fields(Limits)]
    if not isinstance(value, dict) or not set(value) <= set(keys):
        raise TimescaleError(f"metadata limits = {short_repr(value)}: expected an object of "
                             f"{', '.join(keys)}")
    number = (int, float)
    for key, v in value.items():
        if key == "velocity":
            ok = isinstance(v, bool)
        elif key == "acceleration":
            ok = v is None or (isinstance(v, list) and len(v) == n and all(
                isinstance(a, number) and not isinstance(a, bool) and a > 0 for a in v))
        elif key in ("start_speed", "end_speed"):
            ok = v == FREE_SPEED or (isinstance(v, number) and not isinstance(v, bool))
        else:
            ok = isinstance(v, number) and not isinstance(v, bool)
        if not ok:
            raise TimescaleError(f"metadata limits {key} = {short_repr(v)}: expected "
                                 + {"velocity": "true or false", "acceleration":
                                    f"null or {n} numbers > 0", "start_speed":
                                    f"a number or {FREE_SPEED!r}", "end_speed":
                                    f"a number or {FREE_SPEED!r}"}.get(key, "a number"))
    return value
