"""The built-in robots ``lab2`` and ``planar2``, defined as data in ``models/robots/``.

Both are built as Pinocchio models, so they go through the same symbolic tree
algorithms (and the same checks against Pinocchio) as URDF arms:

* ``lab2``, the paper's decoupled lab robot, eq. (25): two independent
  prismatic joints from the base, point masses ``m_i``, viscous friction
  ``d_i``, no gravity, so that ``m_i q_i'' + d_i q_i' = tau_i``;
* ``planar2``, a planar two-link arm with revolute joints about z and gravity
  along -y, links along x.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ..data import models_dir, read_toml
from ..errors import RobotModelError
from .model import JointLimits, Robot

BUILTIN_ROBOTS = ("lab2", "planar2")


def _num(joint: dict[str, Any], key: str, robot: str, default: float | None = None) -> float:
    if key not in joint:
        if default is not None:
            return default
        raise RobotModelError(f"robot {robot!r}: joint {joint.get('name')!r} misses key {key!r}")
    value = joint[key]
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise RobotModelError(
            f"robot {robot!r}: joint {joint.get('name')!r} key {key!r} is {value!r}, "
            "expected a number")
    return float(value)


def load_builtin_robot(name: str) -> Robot:
    """Build ``lab2`` or ``planar2`` from its TOML file in ``models/robots/``."""
    spec = read_toml(models_dir() / "robots" / f"{name}.toml")
    joints = spec.get("joints", [])
    if not joints:
        raise RobotModelError(f"robot {name!r}: its model file defines no [[joints]]")
    model = pin.Model()
    model.gravity = pin.Motion(np.array(spec.get("gravity", [0.0, 0.0, -9.81]), float),
                               np.zeros(3))
    kind = spec.get("kind")
    parent = 0
    lower, upper, vel, torque, damping = [], [], [], [], []
    for i, j in enumerate(joints):
        jname = str(j.get("name", f"joint{i + 1}"))
        mass = _num(j, "mass", name)
        if kind == "decoupled":
            axis = ("PX", "PY", "PZ")[i] if i < 3 else None
            if axis is None:
                raise RobotModelError(f"robot {name!r}: a decoupled robot has at most 3 joints")
            jm = getattr(pin, f"JointModel{axis}")()
            jid = model.addJoint(0, jm, pin.SE3.Identity(), jname)
            inertia = pin.Inertia(mass, np.zeros(3), np.zeros((3, 3)))
        elif kind == "planar-serial":
            offset = 0.0 if i == 0 else _num(joints[i - 1], "length", name)
            placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
            jid = model.addJoint(parent, pin.JointModelRZ(), placement, jname)
            rot = np.diag([0.0, 0.0, _num(j, "inertia", name)])
            inertia = pin.Inertia(mass, np.array([_num(j, "com", name), 0.0, 0.0]), rot)
            parent = jid
        else:
            raise RobotModelError(
                f"robot {name!r}: kind {kind!r} is unknown, expected 'decoupled' or "
                "'planar-serial'")
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        lo, hi = j.get("position_limits", [-np.inf, np.inf])
        lower.append(float(lo))
        upper.append(float(hi))
        vel.append(_num(j, "velocity_limit", name, np.inf))
        torque.append(_num(j, "torque_limit", name))
        damping.append(_num(j, "damping", name, 0.0))
    limits = JointLimits(np.array(lower), np.array(upper), np.array(vel), np.array(torque))
    return Robot(name, model, limits, np.array(damping),
                 description=str(spec.get("description", "")), source=f"models/robots/{name}.toml",
                 units=spec.get("units"))
