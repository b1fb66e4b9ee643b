"""The checks of a plan file that ``export-c`` reads (:mod:`timescale.export.plan_file`):
its arrays and metadata are what ``plan()`` wrote (:data:`PLAN_ARRAYS`, :data:`PLAN_KEYS`,
each entry of its type and agreeing with the robot and path rebuilt from it), its joint
table is what the robot, path and profile give (recomputed with Pinocchio), and that
motion holds the limits the metadata states.  Each check raises a
:class:`~timescale.errors.TimescaleError` naming the value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TimescaleError
from ..planning.profile import short_repr
from ..planning.trajectory import PLAN_FILE_HINT
from ..tolerances import PLAN_FILE_TOLERANCE

#: The arrays of a plan file, as ``NominalTrajectory.save`` writes them.
PLAN_ARRAYS = ("metadata", "profile_s", "profile_xa", "profile_xb", "profile_da",
               "profile_db", "profile_mvc_s", "profile_mvc_x", "profile_meta", "joint_table")


def check_arrays(file: Path) -> None:
    """No array in ``file`` (read already, so a zip of ``.npy``) but :data:`PLAN_ARRAYS`."""
    import zipfile

    with zipfile.ZipFile(file) as archive:
        unknown = sorted({n.removesuffix(".npy") for n in archive.namelist()}
                         - set(PLAN_ARRAYS))
    if unknown:
        raise TimescaleError(f"{str(file)!r} holds {short_repr(', '.join(unknown))}, which "
                             f"plan() does not write: expected the arrays "
                             f"{', '.join(PLAN_ARRAYS)}", hint=PLAN_FILE_HINT)


#: The entries of a plan's metadata, as ``plan()`` and ``NominalTrajectory.save`` write them.
PLAN_KEYS = ("robot", "robot_source", "robot_torque_limits", "robot_damping", "path",
             "path_interval", "waypoints", "limits", "torque_limits", "extra_constraints",
             "method", "grid", "versions", "joints", "joint_units")


def check_metadata(meta: dict[str, Any], robot: Any, path: Any, prof: Any
                    ) -> dict[str, Any]:
    """Every entry of :data:`PLAN_KEYS` there, nothing else, each of ``plan()``'s type and
    agreeing with the rebuilt ``robot`` (its name, joints, units; the torque limits its
    limits times the plan's scale) and the profile (the grid at most its cells); returns
    the ``limits`` entry checked (:func:`limits`)."""
    from ..planning.constraints import Limits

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
    limits = limits_entry(meta["limits"], robot.n)
    missing = [k for k in ("torque_scale", "velocity", "acceleration", "start_speed",
                           "end_speed") if k not in limits]
    if missing:
        raise TimescaleError(f"metadata limits lacks {', '.join(missing)}: expected every "
                             "entry plan() writes")
    scale = limits["torque_scale"]
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise TimescaleError(f"metadata limits torque_scale = {short_repr(scale)}: expected "
                             "a finite number > 0")
    try:
        Limits(**limits)      # the one check of a start and end speed
    except TimescaleError as exc:
        raise TimescaleError(f"metadata limits: {exc}") from None
    check_ends(limits, prof, path)
    tau = numbers(meta, "torque_limits", positive=True)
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
    if meta["method"] not in ("phase-plane", "collocation") or meta["method"] != prof.method:
        raise TimescaleError(f"metadata method = {short_repr(meta['method'])}: expected "
                             f"the profile's own, {prof.method!r}")
    if grid_entry(meta) > prof.s.size - 1:
        raise TimescaleError(f"metadata grid = {meta['grid']}: expected at most the "
                             f"profile's {prof.s.size - 1} cells")
    versions = meta["versions"]
    if not (isinstance(versions, dict)
            and all(isinstance(v, str) for v in versions.values())):
        raise TimescaleError(f"metadata versions = {short_repr(versions)}: expected an "
                             "object of package versions (texts)")
    return limits


def check_ends(limits: dict[str, Any], prof: Any, path: Any) -> None:
    """The profile starts and ends at the speeds its metadata's limits ask for: ``s'^2`` =
    the speed squared (to :data:`PLAN_FILE_TOLERANCE` of ``max(1, s'^2)``) unless the path
    is at rest at that end (``f' = 0``: the joints rest whatever ``s'`` is, and the
    planner leaves or arrives there as fast as the limits allow); a free end (``"max"``)
    not at rest where the limit curve is not (a rest-to-rest profile is not a free one)."""
    from ..planning.constraints import FREE_SPEED
    from ..tolerances import ZERO_INERTIA_RELATIVE

    s = np.linspace(path.s0, path.sf, 101)
    fd = np.abs(np.reshape(path(s)[1], (s.size, -1)))
    rest = ZERO_INERTIA_RELATIVE * max(1.0, float(fd.max()))   # f' = 0 but for round-off
    for k, key, x in ((0, "start_speed", prof.xa[0]), (1, "end_speed", prof.xb[-1])):
        asked = limits[key]
        at_rest = bool(np.all(fd[-k] <= rest))
        if asked == FREE_SPEED:
            mvc = None if prof.mvc_x is None else prof.mvc_x[-k]
            if x == 0 and (mvc is None or mvc > 0) and not at_rest:
                raise TimescaleError(f"metadata limits {key} = 'max' (a free end), but the "
                                     "profile is at rest there: expected the plan's own "
                                     "limits")
        elif abs(x - asked**2) > PLAN_FILE_TOLERANCE * max(1.0, asked**2) and not at_rest:
            raise TimescaleError(f"metadata limits {key} = {asked!r} 1/s, but the profile "
                                 f"{'starts' if k == 0 else 'ends'} at s' = {np.sqrt(x):.6g} "
                                 "1/s: expected the plan's own limits")


def check_tool_speeds(extra: list[dict], s: np.ndarray, motion: tuple[np.ndarray, ...],
                       robot: Any, path: Any, certified: bool) -> None:
    """Each tool speed limit of ``extra`` (``ToolSpeed.describe()``: ``v_max``, ``joint``,
    ``offset``) rebuilt and held on the joint table's motion to 1 +
    :data:`DENSE_CHECK_TOLERANCE` (Pinocchio's frame velocity); a user's own kind of
    constraint, whose description need not rebuild it, is not checked here."""

    from ..planning.constraint_kinds import Motion, ToolSpeed
    from ..tolerances import DENSE_CHECK_TOLERANCE

    for e in extra:
        if e.get("kind") != ToolSpeed.kind:
            continue
        if set(e) != {"kind", "v_max", "joint", "offset"}:
            raise TimescaleError(f"metadata extra constraint {short_repr(e)}: expected a "
                                 "tool speed's kind, v_max, joint and offset")
        try:
            tool = ToolSpeed(robot, e["v_max"], e["joint"], e["offset"])
        except (TimescaleError, TypeError, ValueError) as exc:
            raise TimescaleError(f"metadata extra constraint {short_repr(e)}: {exc}") from None
        qd, qdd, tau = motion
        q = np.reshape(path(s)[0], qd.shape)
        ratio = float(tool.check(robot, Motion(s, q, qd, qdd, tau)).max())
        if ratio > 1 + DENSE_CHECK_TOLERANCE:
            _exceeds(f"tool speed limit {tool.v_max:g} m/s at {tool.joint}", ratio, certified)


def check_limits(motion: tuple[np.ndarray, ...], robot: Any, limits: dict[str, Any],
                  torque_limits: list[float], certified: bool = True) -> None:
    """The joint table's motion ``(qd, qdd, tau)``, recomputed (:func:`check_table`),
    within the limits the metadata states, to 1 + :data:`DENSE_CHECK_TOLERANCE` (what
    ``plan()`` certifies): torque, and velocity and acceleration where they were limited.
    A collocation plan (not ``certified`` between its nodes, which ``plan()`` warned of)
    is exported with a warning instead."""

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
            _exceeds(f"{what} limit of {robot.joint_names[j]} ({bound[j]:.6g})", ratio[k, j],
                     certified)


def check_table(table: np.ndarray, robot: Any, path: Any, prof: Any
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


def numbers(meta: dict[str, Any], key: str, positive: bool = False) -> list[float]:
    """``meta[key]``: a non-empty list of finite numbers (> 0, or >= 0)."""
    value = meta.get(key)
    ok = (isinstance(value, list) and value
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
    if not ok or not all(np.isfinite(v) and (v > 0 if positive else v >= 0) for v in value):
        raise TimescaleError(f"metadata {key} = {short_repr(value)}: expected a list of one "
                             f"finite number {'> 0' if positive else '>= 0'} per joint")
    return [float(v) for v in value]


def table_of(value: Any, what: str) -> np.ndarray:
    """``value`` (JSON lists) as a 2-D array of finite numbers, or a clean error."""
    rows = value if isinstance(value, list) else None
    ok = (rows and all(isinstance(r, list) and r and len(r) == len(rows[0]) for r in rows)
          and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                  for r in rows for v in r))
    if not ok or not np.all(np.isfinite(np.asarray(rows, float))):
        raise TimescaleError(f"{what} = {short_repr(value)}: expected rows of finite numbers, "
                             "all of one length")
    return np.asarray(rows, float)


def grid_entry(meta: dict[str, Any]) -> int:
    """The metadata's ``grid``: the planner's number of cells, an integer from 1 to
    :data:`~timescale.bounds.EXPORT_MAX_GRID`."""
    from ..bounds import EXPORT_MAX_GRID

    grid = meta.get("grid")
    if not isinstance(grid, int) or isinstance(grid, bool) or not 1 <= grid <= EXPORT_MAX_GRID:
        raise TimescaleError(f"metadata grid = {short_repr(grid)}: expected the planner's number "
                             f"of cells, an integer from 1 to {EXPORT_MAX_GRID} "
                             "(timescale.bounds.EXPORT_MAX_GRID)")
    return grid


def check_grid_nodes(constraints: Any, grid: int, prof: Any) -> None:
    """The re-planner's nodes for ``grid`` (the plan's first grid of that many cells,
    :func:`~timescale.planning.grid_nodes.plan_grid`) are nodes of the phase-plane plan's
    own grid (its MVC's, which refines them), to round-off: a ``grid`` edited in the file
    is refused."""
    from ..planning.grid_nodes import plan_grid

    if prof.mvc_s is None:      # a collocation plan: no grid of the planner's to hold to
        return
    nodes = plan_grid(constraints, grid)
    span = constraints.dynamics.path.sf - constraints.dynamics.path.s0
    k = np.clip(np.searchsorted(prof.mvc_s, nodes), 1, prof.mvc_s.size - 1)
    gap = np.minimum(np.abs(prof.mvc_s[k] - nodes), np.abs(prof.mvc_s[k - 1] - nodes))
    if gap.max() > PLAN_FILE_TOLERANCE * span:
        raise TimescaleError(f"metadata grid = {grid}: the re-planner's {nodes.size} nodes "
                             "are not nodes of the plan's own grid (off by up to "
                             f"{gap.max():.3g}): expected the grid it was planned on")


def limits_entry(value: Any, n: int) -> dict[str, Any]:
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


def _exceeds(limit: str, ratio: float, certified: bool) -> None:
    """The motion exceeds ``limit`` by ``ratio``: refused, or for a collocation plan (not
    ``certified`` between its nodes, which ``plan()`` warned of) a warning."""
    import warnings

    from ..tolerances import DENSE_CHECK_TOLERANCE

    text = f"the motion exceeds its metadata's {limit} by a factor {ratio:.6g}"
    if not certified:
        warnings.warn(f"{text} (a collocation plan, not certified between its nodes)",
                      stacklevel=3)
        return
    raise TimescaleError(f"{text}: expected a plan within its limits (to 1 + "
                         f"{DENSE_CHECK_TOLERANCE:g})",
                         hint="the limits in the file were edited after planning: plan it "
                              "again")

