"""Limits along a path in one coefficient form, for every planner.

Each constraint row ``r`` reads

    lo_r <= A_r(s) s'' + B_r(s) s'^2 + C_r(s) s' + D_r(s) <= hi_r

* joint torques (always): ``(A, B, C, D) = (a1, a2, a3, a4)``, ``[-tau_max, tau_max]``;
* joint accelerations (optional): ``q'' = f' s'' + f'' s'^2``, so
  ``(f', f'', 0, 0)``, ``[-qdd_max, qdd_max]``;

and joint velocities (optional) bound ``s'`` alone: ``|f'_i(s)| s' <= qd_max_i``.
This is toppra's single coefficient form, with the viscous term ``C s'`` kept
explicit (toppra has no room for it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import TimescaleError
from .projection import PathSample, ProjectedDynamics
from .tolerances import PATH_LIMIT_CHECK_POINTS, ZERO_INERTIA_RELATIVE


@dataclass(frozen=True)
class Limits:
    """What a plan must respect.

    Attributes:
        torque_scale: factor on the robot's torque limits (1 = as loaded).
        velocity: use the robot's joint velocity limits (where finite).
        acceleration: joint acceleration limits (n,), rad/s^2 or m/s^2; None for none.
        start_speed, end_speed: path speed ``s'`` at ``s0`` and ``sf`` (1/s), >= 0.
    """

    torque_scale: float = 1.0
    velocity: bool = True
    acceleration: Sequence[float] | None = None
    start_speed: float = 0.0
    end_speed: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.torque_scale) and self.torque_scale > 0):
            raise TimescaleError(f"torque scale {self.torque_scale!r}: expected a number > 0")
        for what in ("start_speed", "end_speed"):
            value = getattr(self, what)
            if not (np.isfinite(value) and value >= 0):
                raise TimescaleError(f"{what} {value!r}: expected a finite path speed >= 0")

    def as_dict(self) -> dict:
        return {"torque_scale": self.torque_scale, "velocity": self.velocity,
                "acceleration": None if self.acceleration is None else
                [float(a) for a in self.acceleration],
                "start_speed": self.start_speed, "end_speed": self.end_speed}


@dataclass(frozen=True)
class ConstraintRows:
    """Constraint coefficients on a grid of N values of ``s``.

    ``A, B, C, D``: (N, R); ``lo, hi``: (R,); ``x_velocity``: (N,) the bound on
    ``s'^2`` from joint velocity limits (inf where none); ``labels``: (R,)
    names such as ``"torque panda_joint1"``.
    """

    s: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    x_velocity: np.ndarray
    labels: tuple[str, ...] = field(default=())
    velocity_labels: tuple[str, ...] = field(default=())
    velocity_binding: np.ndarray | None = None
    x_velocity_joints: np.ndarray | None = None

    @property
    def n_rows(self) -> int:
        return self.A.shape[1]

    def sddot_bounds(self, x: np.ndarray, eps: np.ndarray):
        """``u_min, u_max`` (N,) on ``s''`` at ``s'^2 = x`` (N,), and whether the rows
        that do not involve ``s''`` hold (N,) - paper eqs. (11)-(13).

        ``eps`` (R,): a row with ``|A| <= eps`` bounds ``s'`` only (a zero-inertia
        point; the paper's ``b1_i = 0`` case).
        """
        x = np.maximum(np.asarray(x, float), 0.0)[:, None]
        rest = self.B * x + self.C * np.sqrt(x) + self.D
        up, dn = self.hi - rest, self.lo - rest
        pos, neg = self.A > eps, self.A < -eps
        safe = np.where(pos | neg, self.A, 1.0)
        upper = np.where(pos, up / safe, np.where(neg, dn / safe, np.inf))
        lower = np.where(pos, dn / safe, np.where(neg, up / safe, -np.inf))
        slack = 1e-12 * np.abs(self.hi)
        static = np.where(pos | neg, True, (dn <= slack) & (up >= -slack))
        return lower.max(axis=1), upper.min(axis=1), static.all(axis=1)


class PathConstraints:
    """The constraint rows of a robot along a path under :class:`Limits`.

    Args:
        dynamics: the projected dynamics (robot and path).
        limits: torque scale, velocity and acceleration limits, end speeds.
    """

    def __init__(self, dynamics: ProjectedDynamics, limits: Limits | None = None) -> None:
        self.dynamics = dynamics
        self.limits = limits or Limits()
        robot = dynamics.robot
        n = robot.n
        self.torque_max = robot.torque_limits * self.limits.torque_scale
        acc = self.limits.acceleration
        if acc is not None:
            acc = np.asarray(acc, dtype=float).reshape(-1)
            if acc.shape != (n,) or np.any(~(acc > 0)) or not np.all(np.isfinite(acc)):
                raise TimescaleError(
                    f"acceleration limits {acc.tolist()}: expected {n} finite values > 0 "
                    f"(one per joint of {robot.name!r}; a large value leaves a joint free)")
        self.acceleration_max = acc
        vel = robot.limits.velocity if self.limits.velocity else np.full(n, np.inf)
        self.velocity_max = np.asarray(vel, dtype=float)
        names = robot.joint_names
        labels = [f"torque {j}" for j in names]
        if acc is not None:
            labels += [f"acceleration {j}" for j in names]
        self.labels = tuple(labels)

    def rows(self, s: np.ndarray) -> ConstraintRows:
        """The coefficients at the values ``s`` (N,), in one batched evaluation."""
        return self.rows_from_sample(self.dynamics.sample(s))

    @cached_property
    def zero_inertia_eps(self) -> np.ndarray:
        """Per row, the ``|A|`` below which the row does not bound ``s''`` (R,):
        :data:`~timescale.tolerances.ZERO_INERTIA_RELATIVE` of its largest value."""
        path = self.dynamics.path
        A = np.abs(self.rows(path.grid(PATH_LIMIT_CHECK_POINTS)).A).max(axis=0)
        return ZERO_INERTIA_RELATIVE * np.maximum(A, 1e-300)

    def velocity_curve(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The joint-velocity limit on ``s'^2`` at ``s`` (N,), ``min_i (qd_max_i / |f'_i|)^2``,
        and its slope ``d/ds`` (inf and 0 where no joint velocity is limited)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        if not np.isfinite(self.velocity_max).any():
            return np.full(s.size, np.inf), np.zeros(s.size)
        _, fd, fdd = self.dynamics.path(s)
        with np.errstate(divide="ignore", invalid="ignore"):
            xv = (self.velocity_max[None, :] / np.abs(fd)) ** 2
            xv = np.where(np.isfinite(self.velocity_max)[None, :], xv, np.inf)
            j = np.argmin(xv, axis=1)
            k = np.arange(s.size)
            vmax, f1, f2 = self.velocity_max[j], fd[k, j], fdd[k, j]
            x = xv[k, j]
            slope = np.where(np.isfinite(x), -2 * vmax**2 * f2 / f1**3, 0.0)
        return x, slope

    def sddot_limits(self, s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``u_min, u_max`` (N,) on ``s''`` at the points ``(s, s'^2 = x)``."""
        rows = self.rows(np.asarray(s, dtype=float).reshape(-1))
        return rows.sddot_bounds(x, self.zero_inertia_eps)[:2]

    def rows_from_sample(self, p: PathSample) -> ConstraintRows:
        A, B, C, D = [p.a1], [p.a2], [p.a3], [p.a4]
        lo, hi = [-self.torque_max], [self.torque_max]
        if self.acceleration_max is not None:
            zero = np.zeros_like(p.dq)
            A.append(p.dq)
            B.append(p.ddq)
            C.append(zero)
            D.append(zero)
            lo.append(-self.acceleration_max)
            hi.append(self.acceleration_max)
        with np.errstate(divide="ignore"):
            xv = (self.velocity_max[None, :] / np.abs(p.dq)) ** 2
        xv = np.where(np.isfinite(self.velocity_max)[None, :], xv, np.inf)
        return ConstraintRows(
            s=p.s, A=np.hstack(A), B=np.hstack(B), C=np.hstack(C), D=np.hstack(D),
            lo=np.concatenate(lo), hi=np.concatenate(hi), x_velocity=xv.min(axis=1),
            labels=self.labels,
            velocity_labels=tuple(f"velocity {j}" for j in self.dynamics.robot.joint_names),
            velocity_binding=np.argmin(xv, axis=1), x_velocity_joints=xv)
