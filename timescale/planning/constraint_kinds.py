"""Constraints as objects: each kind of limit emits rows of one coefficient form.

A constraint is one of two forms, and the planner needs nothing else from it:

* **rows** bound the path acceleration: for each row ``r``

      lo_r <= A_r(s) s'' + B_r(s) s'^2 + C_r(s) s' + D_r(s) <= hi_r

  (joint torques: ``(a1, a2, a3, a4)``; joint accelerations ``q'' = f' s'' + f'' s'^2``:
  ``(f', f'', 0, 0)``);
* **speeds** bound the path speed alone: ``|w_k(s)| s' <= v_k`` for a velocity
  ``w_k`` per unit of ``s'`` (a joint's ``f'_k``; a tool point's ``J(f) f'``), given as
  ``g_k = |w_k|^2`` and its slope ``dg_k/ds``, so that ``s'^2 <= v_k^2 / g_k``.

Each constraint also checks itself, independently of the planner, on an exported
motion (``q, q', q''`` and Pinocchio's torques): :meth:`Constraint.check` returns the
ratio of the limited quantity to its limit at every point.

The planner's compiled code depends only on the number of rows, so adding a
constraint - a subclass with :meth:`rows` or :meth:`speeds`, and :meth:`check` - needs
no change to it.  :class:`ToolSpeed` (the Cartesian speed of a point on a link) is the
example that is not a joint limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ..errors import TimescaleError
from ..projection import PathSample


@dataclass(frozen=True)
class RowBlock:
    """Rows of one constraint at N points: ``A, B, C, D`` (N, k), ``lo, hi`` (k,),
    ``labels`` (k,)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    labels: tuple[str, ...]


@dataclass(frozen=True)
class SpeedBlock:
    """Speed bounds of one constraint at N points: ``g = |w|^2`` and ``dg = d g / ds``
    (N, k), the limits ``v`` (k,) (on ``|w| s'``), ``labels`` (k,)."""

    g: np.ndarray
    dg: np.ndarray
    v: np.ndarray
    labels: tuple[str, ...]


@dataclass(frozen=True)
class Motion:
    """An exported motion at N points, for the independent checks: ``s`` (N,);
    ``q, qd, qdd`` (N, n) (``q`` as timescale's coordinates); ``tau`` (N, n) from
    Pinocchio's inverse dynamics plus viscous friction."""

    s: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray


class Constraint:
    """A limit along the path (see the module docstring).  Subclasses implement
    :meth:`rows` or :meth:`speeds`, and :meth:`check`."""

    #: what the limit is on, for reports ("torque", "tool speed", ...)
    kind: str = "constraint"
    #: "rows" (bounds s'') or "speeds" (bounds s' alone)
    form: str = "rows"
    #: one label per row or speed
    labels: tuple[str, ...] = ()

    def rows(self, sample: PathSample) -> RowBlock | None:
        """Rows bounding ``s''`` at the sampled points, or None."""
        return None

    def speeds(self, sample: PathSample) -> SpeedBlock | None:
        """Bounds on ``s'`` alone at the sampled points, or None."""
        return None

    def check(self, robot: Any, motion: Motion) -> np.ndarray:
        """The ratio (N, k) of the limited quantity to its limit on ``motion``,
        computed without the planner (1 = at the limit)."""
        raise NotImplementedError

    def describe(self) -> dict:
        """JSON-safe description (what and the limits)."""
        return {"kind": self.kind}


def _per_joint(values: Any, n: int, what: str, robot_name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or np.any(~(arr > 0)):
        raise TimescaleError(f"{what} {arr.tolist()}: expected {n} values > 0 (one per "
                             f"joint of {robot_name!r})")
    return arr


class JointTorque(Constraint):
    """``|tau_i| <= tau_max_i``, ``tau = a1 s'' + a2 s'^2 + a3 s' + a4`` (eq. 2)."""

    kind = "torque"

    def __init__(self, limits: np.ndarray, joint_names: Sequence[str]) -> None:
        self.limits = np.asarray(limits, dtype=float)
        self.labels = tuple(f"torque {j}" for j in joint_names)

    def rows(self, p: PathSample) -> RowBlock:
        return RowBlock(p.a1, p.a2, p.a3, p.a4, -self.limits, self.limits, self.labels)

    def check(self, robot, motion: Motion) -> np.ndarray:
        return np.abs(motion.tau) / self.limits

    def describe(self) -> dict:
        return {"kind": self.kind, "limits": self.limits.tolist()}


class JointAcceleration(Constraint):
    """``|q''_i| <= qdd_max_i``, ``q'' = f' s'' + f'' s'^2``."""

    kind = "acceleration"

    def __init__(self, limits: Any, joint_names: Sequence[str], robot_name: str = "") -> None:
        n = len(joint_names)
        arr = np.asarray(limits, dtype=float).reshape(-1)
        if arr.shape != (n,) or np.any(~(arr > 0)) or not np.all(np.isfinite(arr)):
            raise TimescaleError(
                f"acceleration limits {arr.tolist()}: expected {n} finite values > 0 "
                f"(one per joint of {robot_name!r}; a large value leaves a joint free)")
        self.limits = arr
        self.labels = tuple(f"acceleration {j}" for j in joint_names)

    def rows(self, p: PathSample) -> RowBlock:
        zero = np.zeros_like(p.dq)
        return RowBlock(p.dq, p.ddq, zero, zero, -self.limits, self.limits, self.labels)

    def check(self, robot, motion: Motion) -> np.ndarray:
        return np.abs(motion.qdd) / self.limits

    def describe(self) -> dict:
        return {"kind": self.kind, "limits": self.limits.tolist()}


class JointVelocity(Constraint):
    """``|q'_i| = |f'_i| s' <= qd_max_i`` (joints without a finite limit are left out)."""

    kind = "velocity"
    form = "speeds"

    def __init__(self, limits: np.ndarray, joint_names: Sequence[str]) -> None:
        self.limits = np.asarray(limits, dtype=float)
        self.joints = np.flatnonzero(np.isfinite(self.limits))
        self.labels = tuple(f"velocity {joint_names[j]}" for j in self.joints)

    def speeds(self, p: PathSample) -> SpeedBlock | None:
        if self.joints.size == 0:
            return None
        w, dw = p.dq[:, self.joints], p.ddq[:, self.joints]
        return SpeedBlock(w * w, 2 * w * dw, self.limits[self.joints], self.labels)

    def check(self, robot, motion: Motion) -> np.ndarray:
        return np.abs(motion.qd[:, self.joints]) / self.limits[self.joints]

    def describe(self) -> dict:
        return {"kind": self.kind, "limits": self.limits.tolist()}


class ToolSpeed(Constraint):
    """The Cartesian speed of a point fixed on a link: ``|d p / dt| <= v_max`` (m/s).

    ``p(q)`` is the point ``offset`` (m, in the frame of joint ``joint``; default the
    last joint) in the base frame; along the path ``dp/dt = J(f) f' s'``, so the limit
    bounds ``s'`` alone: ``s'^2 <= v_max^2 / |J(f) f'|^2``.  ``|J f'|^2`` and its slope
    are generated from the robot's kinematic tree (CasADi, compiled once per robot,
    joint and offset); :meth:`check` computes the point's velocity with Pinocchio.
    """

    kind = "tool speed"
    form = "speeds"

    def __init__(self, robot: Any, v_max: float, joint: str | None = None,
                 offset: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        if not (np.isfinite(v_max) and v_max > 0):
            raise TimescaleError(f"tool speed {v_max!r}: expected a speed > 0 (m/s)")
        names = list(robot.joint_names)
        joint = names[-1] if joint is None else joint
        if joint not in names:
            raise TimescaleError(f"tool joint {joint!r}: expected one of {', '.join(names)}")
        offset = np.asarray(offset, dtype=float).reshape(-1)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise TimescaleError(f"tool offset {offset.tolist()}: expected 3 numbers (m)")
        self.robot, self.v_max, self.joint, self.offset = robot, float(v_max), joint, offset
        self.index = names.index(joint)
        self.labels = (f"tool speed at {joint} + {offset.tolist()}",)

    @cached_property
    def _function(self):
        from ..codegen.batch import BatchFunction, dense_function
        from ..codegen.compile import c_identifier, compile_functions

        n = self.robot.n
        q, dq, ddq = (ca.SX.sym(v, n) for v in ("q", "dq", "ddq"))
        R, p = self.robot.tree.placement(q, self.index)
        point = R @ ca.DM(self.offset) + p
        J = ca.jacobian(point, q)
        w = J @ dq                                   # velocity per unit of s'
        dw = ca.jacobian(w, q) @ dq + J @ ddq        # its derivative along s
        g, dg = ca.dot(w, w), 2 * ca.dot(w, dw)
        tag = c_identifier(f"{self.robot.name}_{self.joint}")
        fn = dense_function(f"tool_speed_{tag}", [q, dq, ddq], ca.cse([g, dg]),
                            ["q", "dq", "ddq"], ["g", "dg"])
        return BatchFunction(compile_functions([fn], f"tool_speed_{tag}")[0])

    def speeds(self, p: PathSample) -> SpeedBlock:
        g, dg = self._function(p.q, p.dq, p.ddq)
        return SpeedBlock(np.reshape(g, (-1, 1)), np.reshape(dg, (-1, 1)),
                          np.array([self.v_max]), self.labels)

    def check(self, robot, motion: Motion) -> np.ndarray:
        import pinocchio as pin

        model = robot.pinocchio_model
        data = model.createData()
        jid = model.getJointId(self.joint)
        qp = robot.to_pinocchio_configuration(motion.q)
        speed = np.empty(motion.s.size)
        for k in range(motion.s.size):
            pin.forwardKinematics(model, data, qp[k], motion.qd[k])
            v = data.v[jid]                       # the joint frame's velocity, local
            local = v.linear + np.cross(v.angular, self.offset)
            speed[k] = np.linalg.norm(data.oMi[jid].rotation @ local)
        return (speed / self.v_max)[:, None]

    def describe(self) -> dict:
        return {"kind": self.kind, "v_max": self.v_max, "joint": self.joint,
                "offset": self.offset.tolist()}
