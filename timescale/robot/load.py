"""``load_robot``: one entry point for built-in robots, example-robot-data arms and URDF files."""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..errors import RobotModelError
from .builtin import BUILTIN_ROBOTS, load_builtin_robot
from .model import Robot
from .urdf import EXAMPLE_ROBOTS, load_example_robot, load_urdf

PerJoint = float | Sequence[float] | Mapping[str, float]


def robot_names() -> list[str]:
    """Names :func:`load_robot` accepts besides URDF file paths."""
    return list(BUILTIN_ROBOTS) + list(EXAMPLE_ROBOTS)


def load_robot(
    name_or_urdf: str | Path,
    *,
    locked: Mapping[str, float] | None = None,
    torque_limits: PerJoint | None = None,
    velocity_limits: PerJoint | None = None,
    damping: PerJoint | None = None,
) -> Robot:
    """Load a robot by name (``lab2``, ``planar2``, ``ur5``, ``panda``, ...) or URDF path.

    Args:
        name_or_urdf: a name from :func:`robot_names` or the path of a URDF file.
        locked: joints to lock at a position (URDF arms; Panda's fingers are
            locked at 0 by default).  Pass ``{}`` to keep every joint.
        torque_limits: override the torque limits (N m or N): one value, n
            values, or joint name -> value.  Needed where the URDF has none.
        velocity_limits: override the joint velocity limits (rad/s or m/s).
        damping: override the viscous friction coefficients (N m s/rad).

    Raises:
        RobotModelError: unknown name (with close matches), unreadable URDF,
            missing or zero torque limits, negative masses, a massless joint.
    """
    key = str(name_or_urdf)
    overrides = dict(torque_limits=torque_limits, velocity_limits=velocity_limits,
                     damping=damping)
    if key in BUILTIN_ROBOTS:
        if locked:
            raise RobotModelError(f"robot {key!r} has no joints to lock")
        robot = load_builtin_robot(key)
        if torque_limits is not None:
            robot = robot.with_torque_limits(torque_limits)
        if velocity_limits is not None:
            robot = robot.with_velocity_limits(velocity_limits)
        if damping is not None:
            robot = robot.with_friction(damping)
        return robot
    if key in EXAMPLE_ROBOTS:
        options = {} if locked is None else {"locked": locked}
        return load_example_robot(key, **options, **overrides)
    if key.lower().endswith(".urdf") or Path(key).is_file():
        return load_urdf(key, locked=locked, **overrides)
    close = difflib.get_close_matches(key, robot_names(), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise RobotModelError(
        f"unknown robot {key!r}: expected one of {', '.join(robot_names())} "
        f"or the path of a .urdf file{hint}")
