"""``plan()``: robot + path + limits -> a checked minimum-time nominal trajectory.

It chooses the planner (phase-plane by default, or direct collocation), wraps
the profile as a :class:`~timescale.planning.trajectory.NominalTrajectory` with its
metadata, and re-checks that trajectory densely and independently
(:mod:`timescale.planning.recheck`: Pinocchio on the exported motion).

The phase-plane profile is admissible by construction: its cubic cells are
checked against every limit between the nodes and backed off where they
overshoot (:mod:`timescale.planning.admissibility`).  Anything left over the limits,
by either planner, is reported in ``warnings`` (never silently): collocation
enforces its limits at the nodes only.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bounds import MAX_GRID
from ..errors import TimescaleError
from ..path.paths import JointPath
from ..projection import ProjectedDynamics, project
from ..robot.model import Robot
from ..tolerances import DENSE_CHECK_FACTOR, DENSE_CHECK_TOLERANCE, PLAN_CHECK_FACTOR
from .collocation import plan_collocation
from .constraint_kinds import Constraint
from .constraints import FREE_SPEED, Limits, PathConstraints
from .phase_plane import plan_phase_plane
from .profile import PathProfile
from .recheck import DYNAMICS, DenseCheck, dense_check
from .trajectory import NominalTrajectory, versions

METHODS = ("phase-plane", "collocation")
DEFAULT_GRID = {"phase-plane": 1000, "collocation": 400}


def checked_grid(method: str, grid: int | None, name: str = "grid") -> int:
    """``grid`` (None: the method's default) if it is an integer from 4 to the method's
    bound (:data:`timescale.bounds.MAX_GRID`); else a :class:`TimescaleError` naming it as
    ``name`` (the CLI passes ``"--grid"``), before anything is allocated."""
    if method not in METHODS:
        raise TimescaleError(f"method {method!r}: expected one of {', '.join(METHODS)}")
    if grid is None:
        return DEFAULT_GRID[method]
    top = MAX_GRID[method]
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) \
            or not 4 <= grid <= top:
        raise TimescaleError(f"{name} {grid!r}: expected an integer from 4 to {top} for "
                             f"method {method} (timescale.bounds.MAX_GRID[{method!r}])")
    return int(grid)


@dataclass
class Plan:
    """A planned, re-checked trajectory.

    ``profile``: the planner's output; ``trajectory``: it as functions of time;
    ``check``: the independent dense re-check of ``trajectory``; ``solve_time``: the
    planner's own time (s), loading or compiling its generated code included (the
    projection is loaded before it); ``total_time``: the whole of :func:`plan` (s),
    projection, trajectory and re-check included;
    ``warnings``: limits the trajectory exceeds, and anything else a user must know.
    """

    constraints: PathConstraints
    profile: PathProfile
    trajectory: NominalTrajectory
    check: DenseCheck
    method: str
    grid: int
    solve_time: float
    warnings: list[str]
    total_time: float = float("nan")

    @property
    def traversal_time(self) -> float:
        return self.profile.traversal_time

    def summary(self) -> dict[str, Any]:
        """The JSON report of ``timescale plan --json``."""
        return {
            "traversal_time": self.traversal_time,
            "method": self.method,
            "solve_time": self.solve_time,
            "total_time": self.total_time,
            "grid": self.grid,
            "max_torque_ratio": self.check.max_torque_ratio,
            "max_velocity_ratio": self.check.max_velocity_ratio,
            "max_acceleration_ratio": self.check.max_acceleration_ratio,
            "other_ratios": self.check.others,
            "worst_torque": {"s": self.check.worst_torque_s,
                             "joint": self.check.worst_torque_joint},
            "dense_check_points": self.check.points,
            "switch_points": [p.as_dict() for p in self.profile.switch_points],
            "backoff": self.profile.info.get("backoff"),
            "warnings": self.warnings,
            **{k: v for k, v in self.trajectory.metadata.items() if k != "joint_table"},
        }


def plan(
    robot: Robot | ProjectedDynamics,
    path: JointPath | None = None,
    limits: Limits | None = None,
    *,
    method: str = "phase-plane",
    grid: int | None = None,
    warm_start: bool = True,
    extra_constraints: Sequence[Constraint] = (),
    parametric: bool = False,
    check: str = "compiled",
) -> Plan:
    """Plan the minimum-time motion of ``robot`` along ``path`` under ``limits``.

    Args:
        robot: a robot (then ``path`` is required) or already projected dynamics.
        path: the path.
        limits: torque scale, velocity/acceleration limits, end speeds (default: the
            robot's torque and velocity limits, start and end at rest).
        method: ``"phase-plane"`` or ``"collocation"``.
        grid: number of cells (default 1000 for phase-plane, 400 for collocation).
        warm_start: start collocation from a phase-plane profile.
        extra_constraints: limits beyond the joints' (e.g.
            :class:`~timescale.planning.constraint_kinds.ToolSpeed`, or your own
            :class:`~timescale.planning.constraint_kinds.Constraint`).
        parametric: project through the robot tree's parametric projection, so that
            planning a variant of a robot (a payload, an inertia or friction error: a
            true plant's own minimum time) compiles nothing.
        check: how the dense re-check evaluates the torques of the exported motion:
            ``"compiled"`` (the robot's inverse dynamics in generated C, batched) or
            ``"pinocchio"`` (``pinocchio.rnea`` point by point, slower; the tests' choice);
            see :mod:`timescale.planning.recheck`.  A phase-plane plan, certified between
            its nodes, is re-checked at every node from both sides and five points inside
            every cell (about 7 a cell); a collocation plan (limits at its nodes only) on
            ten times its cells besides.

    Raises:
        TimescaleError: bad input; :class:`~timescale.planning.phase_plane.InfeasiblePathError`
            when no trajectory exists.
    """
    t_enter = time.perf_counter()
    grid = checked_grid(method, grid)
    if check not in DYNAMICS:
        raise TimescaleError(f"check {check!r}: expected one of {', '.join(DYNAMICS)}")
    dynamics = robot if isinstance(robot, ProjectedDynamics) else None
    if dynamics is None:
        if path is None:
            raise TimescaleError("plan(robot, path): a path is required")
        dynamics = project(robot, path, parametric=parametric)
    limits = limits or Limits()
    constraints = PathConstraints(dynamics, limits, extra_constraints)
    t0 = time.perf_counter()
    if method == "phase-plane":
        profile = plan_phase_plane(constraints, grid)
    else:
        start = plan_phase_plane(constraints, max(grid, 200)) if warm_start else None
        t0 = time.perf_counter()
        profile = plan_collocation(constraints, grid, warm_start=start)
    solve_time = time.perf_counter() - t0
    robot_obj, path_obj = dynamics.robot, dynamics.path
    metadata = {
        "robot": robot_obj.name, "robot_source": robot_obj.source,
        "robot_torque_limits": robot_obj.torque_limits.tolist(),
        "robot_damping": robot_obj.damping.tolist(), "path": path_obj.name,
        "path_interval": [path_obj.s0, path_obj.sf],
        "waypoints": None if path_obj.waypoints is None else path_obj.waypoints.tolist(),
        "limits": limits.as_dict(), "torque_limits": constraints.torque_max.tolist(),
        "extra_constraints": [c.describe() for c in constraints.extra],
        "method": method, "grid": int(grid), "versions": versions(),
    }
    trajectory = NominalTrajectory(dynamics, profile, metadata=metadata)
    check = dense_check(constraints, trajectory, dynamics=check,
                        factor=PLAN_CHECK_FACTOR if method == "phase-plane" else
                        DENSE_CHECK_FACTOR)
    warnings = list(profile.info.get("warnings", []))
    free = profile.info.get("free_ends", (False, False))
    for what, asked, is_free in (("start_speed", limits.start_speed, free[0]),
                                 ("end_speed", limits.end_speed, free[1])):
        if asked != FREE_SPEED and asked > 0 and is_free:
            warnings.append(f"{what} {asked:g} 1/s has no effect: the path's f'(s) is 0 at "
                            "that end, so the joints are at rest there whatever s' is, and the "
                            "plan moves as fast as the limits allow")
    if check.max_ratio > 1 + DENSE_CHECK_TOLERANCE:
        what = max((check.max_torque_ratio, f"torque {check.worst_torque_joint} "
                    f"(at s = {check.worst_torque_s:.6g})"),
                   (check.max_velocity_ratio or 0.0, "joint velocity"),
                   (check.max_acceleration_ratio or 0.0, "joint acceleration"),
                   *((v, k) for k, v in check.others.items()))
        warnings.append(f"the {method} trajectory exceeds its {what[1]} limit by "
                        f"{(what[0] - 1) * 100:.3g} % between grid points (dense re-check)")
    return Plan(constraints, profile, trajectory, check, method, int(grid), solve_time,
                warnings, time.perf_counter() - t_enter)
