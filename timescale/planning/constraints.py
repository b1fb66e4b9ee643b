"""Limits along a path in one coefficient form, for every planner.

The kinds of limit are objects (:mod:`timescale.planning.constraint_kinds`); this module
stacks them.  Each constraint row ``r`` reads

    lo_r <= A_r(s) s'' + B_r(s) s'^2 + C_r(s) s' + D_r(s) <= hi_r

* joint torques (always): ``(A, B, C, D) = (a1, a2, a3, a4)``, ``[-tau_max, tau_max]``;
* joint accelerations (optional): ``q'' = f' s'' + f'' s'^2``, so
  ``(f', f'', 0, 0)``, ``[-qdd_max, qdd_max]``;

and joint velocities (optional) bound ``s'`` alone: ``|f'_i(s)| s' <= qd_max_i``, as
does a tool speed ``|J(f) f'| s' <= v_max`` (an extra constraint).
This is toppra's single coefficient form, with the viscous term ``C s'`` kept
explicit (toppra has no room for it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ..bounds import ROW_MEMO_MAX_BYTES
from ..errors import TimescaleError
from ..projection import PathSample, ProjectedDynamics
from ..tolerances import (
    MVC_X_CAP,
    PATH_LIMIT_CHECK_POINTS,
    ROUND_OFF_RELATIVE,
    ZERO_INERTIA_RELATIVE,
)
from .constraint_kinds import Constraint, JointAcceleration, JointTorque, JointVelocity

#: The start or end speed that asks for a free end (:class:`Limits`).
FREE_SPEED = "max"
#: The largest start or end path speed (1/s): the planner treats speeds above it as
#: unbounded (``s'^2`` is capped at MVC_X_CAP), and ``s'^2`` of 1e155 overflows.
MAX_PATH_SPEED = float(np.sqrt(MVC_X_CAP))


@dataclass(frozen=True)
class Limits:
    """What a plan must respect.

    Attributes:
        torque_scale: factor on the robot's torque limits (1 = as loaded).
        velocity: use the robot's joint velocity limits (where finite).
        acceleration: joint acceleration limits (n,), rad/s^2 or m/s^2; None for none.
        start_speed, end_speed: path speed ``s'`` at ``s0`` and ``sf`` (1/s), >= 0, or
            ``"max"``: a free end, as fast as the limits allow (toppra's free end: the
            start on the largest speed from which the end can still be reached, the end
            wherever the fastest motion arrives, at most on the limit curve).  Where the
            path has ``f'(s) = 0`` at that end (a clamped spline: the joints start and
            stop at rest whatever ``s'`` is) every end is free: the planner leaves or
            arrives as fast as the limits allow there (``plan()`` says so in its
            warnings when a number other than 0 was asked for).
    """

    torque_scale: float = 1.0
    velocity: bool = True
    acceleration: Sequence[float] | None = None
    start_speed: float | str = 0.0
    end_speed: float | str = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.torque_scale) and self.torque_scale > 0):
            raise TimescaleError(f"torque scale {self.torque_scale!r}: expected a number > 0")
        for what in ("start_speed", "end_speed"):
            value = getattr(self, what)
            if value == FREE_SPEED and isinstance(value, str):
                continue
            if isinstance(value, (str, bool)) or not isinstance(value, (int, float, np.number)) \
                    or not (np.isfinite(value) and 0 <= value <= MAX_PATH_SPEED):
                raise TimescaleError(f"{what} {value!r}: expected a finite path speed from 0 "
                                     f"to {MAX_PATH_SPEED:g} (1/s; the planner's largest, "
                                     f"sqrt(MVC_X_CAP)) or {FREE_SPEED!r} (as fast as the "
                                     "limits allow)")

    @property
    def free(self) -> tuple[bool, bool]:
        """Whether the start and the end speed are free (``"max"``)."""
        return (self.start_speed == FREE_SPEED, self.end_speed == FREE_SPEED)

    def x_ends(self) -> tuple[float, float]:
        """``s'^2`` asked for at the start and the end (1/s^2; 0 where free: the planner
        sets a free end from the limits)."""
        return tuple(0.0 if free else float(v) ** 2 for free, v in
                     zip(self.free, (self.start_speed, self.end_speed)))

    def speed_text(self, which: int) -> str:
        """The start (0) or end (1) speed as a message says it: ``1.5 1/s`` or ``max``."""
        value = (self.start_speed, self.end_speed)[which]
        return FREE_SPEED if self.free[which] else f"{float(value):.6g} 1/s"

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
    names such as ``"torque panda_joint1"``; ``x_velocity_free``, ``x_velocity_slope``
    (N,): that bound as the limits give it (a planner's back-off scales ``x_velocity``,
    not these) and its slope ``d/ds`` (0 where there is none); ``x_velocity_joints``,
    ``x_velocity_slopes`` (N, K): every speed bound's curve and slope, the lowest of which
    (``velocity_binding``) is ``x_velocity_free``.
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
    x_velocity_free: np.ndarray | None = None
    x_velocity_slope: np.ndarray | None = None
    x_velocity_slopes: np.ndarray | None = None

    @property
    def n_rows(self) -> int:
        return self.A.shape[1]

    def take(self, idx: np.ndarray) -> ConstraintRows:
        """The rows at the points ``idx`` (indices into ``s``)."""
        def at(a):  # (np.take along the first axis: several times a[idx] on (N, R))
            return None if a is None else np.take(a, idx, axis=0)
        return ConstraintRows(
            at(self.s), at(self.A), at(self.B), at(self.C), at(self.D), self.lo, self.hi,
            at(self.x_velocity), self.labels, self.velocity_labels, at(self.velocity_binding),
            at(self.x_velocity_joints), at(self.x_velocity_free), at(self.x_velocity_slope),
            at(self.x_velocity_slopes))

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
        slack = ROUND_OFF_RELATIVE * np.abs(self.hi)
        static = np.where(pos | neg, True, (dn <= slack) & (up >= -slack))
        return lower.max(axis=1), upper.min(axis=1), static.all(axis=1)


#: The fields of :class:`ConstraintRows` that hold one entry per point (after ``s``).
_POINT_FIELDS = ("A", "B", "C", "D", "x_velocity", "velocity_binding", "x_velocity_joints",
                 "x_velocity_free", "x_velocity_slope", "x_velocity_slopes")


class _RowMemo:
    """The rows at every ``s`` evaluated so far, keyed by the exact value: ``n`` points in
    arrays of room for more (appended, never changed), ``keys`` (n,) their ``s`` sorted
    and ``order`` (n,) where each lies in them.  At most ``max_bytes`` are kept: a batch
    that would pass it starts the memo afresh."""

    def __init__(self, max_bytes: int = ROW_MEMO_MAX_BYTES) -> None:
        self.max_bytes = max_bytes
        self.width: int | None = None   # bytes a point (known after the first batch)
        self.clear()

    def clear(self) -> None:
        self.n, self.room = 0, 0
        self.keys, self.order = np.empty(0), np.empty(0, np.int64)
        self.store: dict[str, np.ndarray] = {}
        self.first: ConstraintRows | None = None
        self._view: ConstraintRows | None = None

    def room_for(self, points: int) -> bool:
        """Whether ``points`` more fit beside the kept ones; if not, the memo is cleared."""
        if self.width is None or (self.n + points) * self.width <= self.max_bytes:
            return True
        self.clear()
        return False

    def keeps(self, rows: ConstraintRows) -> bool:
        """Whether ``rows`` fit in the memo at all (and, so, the bytes of a point)."""
        self.width = sum(getattr(rows, f)[:1].nbytes for f in _POINT_FIELDS)
        return rows.s.size * self.width <= self.max_bytes

    def lookup(self, s: np.ndarray) -> np.ndarray:
        """Per value of ``s`` (N,), its index in the memo, -1 where it has none."""
        if self.n == 0:
            return np.full(s.size, -1, np.int64)
        pos = np.minimum(np.searchsorted(self.keys, s), self.n - 1)
        return np.where(self.keys[pos] == s, self.order[pos], -1)

    def add(self, rows: ConstraintRows) -> int:
        """Keep ``rows`` (at distinct ``s`` none of which is kept yet, increasing); their
        first index."""
        m, start = rows.s.size, self.n
        if self.n == 0:            # the first batch is kept as it is (read-only)
            self.store = {f: getattr(rows, f) for f in ("s",) + _POINT_FIELDS}
            self.first, self.room = rows, m
            for a in self.store.values():
                a.flags.writeable = False
        else:
            if self.n + m > self.room:
                self.room = max(2 * self.room, self.n + m)
                for f, a in self.store.items():
                    grown = np.empty((self.room,) + a.shape[1:], a.dtype)
                    grown[:self.n] = a[:self.n]
                    self.store[f] = grown
            for f, a in self.store.items():
                a[self.n:self.n + m] = getattr(rows, f)
        self.n += m
        ins = np.searchsorted(self.keys, rows.s)
        self.keys = np.insert(self.keys, ins, rows.s)
        self.order = np.insert(self.order, ins, np.arange(start, start + m))
        self._view = None
        return start

    def view(self) -> ConstraintRows:
        """The kept rows (read-only views; indices as :meth:`lookup` gives them)."""
        if self._view is None:
            parts = {}
            for f, a in self.store.items():
                v = a[:self.n]
                v.flags.writeable = False
                parts[f] = v
            self._view = replace(self.first, **parts)
        return self._view


class PathConstraints:
    """The constraint rows of a robot along a path under :class:`Limits`.

    The limits are constraint objects (:mod:`timescale.planning.constraint_kinds`): joint
    torques always, joint velocities and accelerations as :class:`Limits` says, and any
    ``extra`` ones (a :class:`~timescale.planning.constraint_kinds.ToolSpeed`, or a constraint of
    your own); their rows and speed bounds are stacked into one
    :class:`ConstraintRows` for the planners.

    Args:
        dynamics: the projected dynamics (robot and path).
        limits: torque scale, velocity and acceleration limits, end speeds.
        extra: more constraints.
    """

    def __init__(self, dynamics: ProjectedDynamics, limits: Limits | None = None,
                 extra: Sequence[Constraint] = ()) -> None:
        self.dynamics = dynamics
        self.limits = limits or Limits()
        robot = dynamics.robot
        n, names = robot.n, robot.joint_names
        self.torque_max = robot.torque_limits * self.limits.torque_scale
        self.kinds: list[Constraint] = [JointTorque(self.torque_max, names)]
        vel = robot.limits.velocity if self.limits.velocity else np.full(n, np.inf)
        self.velocity_max = np.asarray(vel, dtype=float)
        if np.isfinite(self.velocity_max).any():
            self.kinds.append(JointVelocity(self.velocity_max, names))
        self.acceleration_max = None
        if self.limits.acceleration is not None:
            acc = JointAcceleration(self.limits.acceleration, names, robot.name)
            self.acceleration_max = acc.limits
            self.kinds.append(acc)
        for c in extra:
            if not isinstance(c, Constraint):
                raise TimescaleError(f"constraint {c!r}: expected a timescale "
                                     "constraint_kinds.Constraint")
            self.kinds.append(c)
        self.extra = tuple(extra)
        self.labels = tuple(lab for c in self.kinds if c.form == "rows" for lab in c.labels)
        self.velocity_labels = tuple(lab for c in self.kinds if c.form == "speeds"
                                     for lab in c.labels)
        self._memo = _RowMemo()

    def rows(self, s: np.ndarray) -> ConstraintRows:
        """The coefficients at the values ``s`` (N,), in one batched evaluation of the
        values not evaluated before (the same numbers: each point's rows depend on its
        ``s`` alone).  The arrays are read-only where they are the memo's own."""
        got, idx, fresh = self._lookup(s)
        return fresh if fresh is not None else got.take(idx)

    def rows_index(self, s: np.ndarray) -> tuple[ConstraintRows, np.ndarray]:
        """Rows holding every value of ``s`` (N,) and, per value, its index in them: the
        memo of every point evaluated so far (the new ones in one batched evaluation), for
        a caller that reads rows by index (the certification) without gathering them."""
        return self._lookup(s)[:2]

    def _lookup(self, s) -> tuple[ConstraintRows, np.ndarray, ConstraintRows | None]:
        """:meth:`rows_index`, and the rows evaluated now where they are those of ``s``
        in its order (every value new, increasing: no gathering needed), else None."""
        s = np.asarray(s, dtype=float).reshape(-1)
        memo = self._memo
        idx = memo.lookup(s)
        miss = idx < 0
        if s.size and not miss.any():
            return memo.view(), idx, None
        if not memo.room_for(int(np.count_nonzero(miss))):   # started afresh: no hits
            idx[:], miss[:] = -1, True
        asked = s[miss]
        new, inv = np.unique(asked, return_inverse=True)
        rows = self.rows_from_sample(self.dynamics.sample(new))
        whole = new.size == s.size and bool(np.all(new == s))
        if memo.n == 0 and not memo.keeps(rows):   # larger than the memo: not kept
            return rows, inv, rows if whole else None
        idx[miss] = memo.add(rows) + inv
        return memo.view(), idx, rows if whole else None

    def rows_extended(self, known: ConstraintRows, s: np.ndarray) -> ConstraintRows:
        """:meth:`rows` at ``s`` (N,, increasing), taking the values ``known`` (rows this
        object gave, at increasing ``s``) holds from it: the same numbers, for a grid
        refined in a few places."""
        s = np.asarray(s, dtype=float)
        j = np.clip(np.searchsorted(known.s, s), 0, known.s.size - 1)
        if (known.s[j] == s).all():
            return known.take(j)
        return self.rows(s)

    @cached_property
    def zero_inertia_eps(self) -> np.ndarray:
        """Per row, the ``|A|`` below which the row does not bound ``s''`` (R,):
        :data:`~timescale.tolerances.ZERO_INERTIA_RELATIVE` of its largest value."""
        path = self.dynamics.path
        A = np.abs(self.rows(path.grid(PATH_LIMIT_CHECK_POINTS)).A).max(axis=0)
        return ZERO_INERTIA_RELATIVE * np.maximum(A, 1e-300)

    def _speed_columns(self, p: PathSample) -> tuple[np.ndarray, np.ndarray]:
        """Per speed bound: ``x <= v^2 / g`` (N, K) and its slope ``-v^2 dg / g^2``."""
        blocks = [b for b in (c.speeds(p) for c in self.kinds if c.form == "speeds")
                  if b is not None]
        if not blocks:
            return np.full((p.s.size, 1), np.inf), np.zeros((p.s.size, 1))
        g, dg = (blocks[0].g, blocks[0].dg) if len(blocks) == 1 else (
            np.hstack([b.g for b in blocks]), np.hstack([b.dg for b in blocks]))
        v2 = np.concatenate([b.v for b in blocks]) ** 2
        none = ~(g > 0)
        safe = np.where(none, 1.0, g)
        x = v2 / safe
        x[none] = np.inf
        slope = -v2 * dg / safe ** 2
        slope[none] = 0.0
        return x, slope

    def velocity_curve(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The speed limit on ``s'^2`` at ``s`` (N,) - the lowest of every bound on ``s'``
        alone (joint velocities, a tool speed, ...) - and its slope ``d/ds`` (inf and 0
        where there is none)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        x, slope = self._speed_columns(self.dynamics.sample(s))
        j = np.argmin(x, axis=1)[:, None]
        x_j = np.take_along_axis(x, j, axis=1)[:, 0]
        return x_j, np.where(np.isfinite(x_j), np.take_along_axis(slope, j, axis=1)[:, 0], 0.0)

    def sddot_limits(self, s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``u_min, u_max`` (N,) on ``s''`` at the points ``(s, s'^2 = x)``."""
        rows = self.rows(np.asarray(s, dtype=float).reshape(-1))
        return rows.sddot_bounds(x, self.zero_inertia_eps)[:2]

    def rows_from_sample(self, p: PathSample) -> ConstraintRows:
        """The rows of every constraint at the sampled points (no memo)."""
        blocks = [c.rows(p) for c in self.kinds if c.form == "rows"]
        xv, slope = self._speed_columns(p)
        j = np.argmin(xv, axis=1)
        free = np.take_along_axis(xv, j[:, None], axis=1)[:, 0]   # = xv.min(axis=1)
        slope_j = np.take_along_axis(slope, j[:, None], axis=1)[:, 0]
        slope_j[~np.isfinite(free)] = 0.0

        def stacked(f):  # (one block, the torques alone, is taken as it is)
            return getattr(blocks[0], f) if len(blocks) == 1 else np.hstack(
                [getattr(b, f) for b in blocks])
        return ConstraintRows(
            s=p.s, A=stacked("A"), B=stacked("B"), C=stacked("C"), D=stacked("D"),
            lo=np.concatenate([b.lo for b in blocks]), hi=np.concatenate([b.hi for b in blocks]),
            x_velocity=free, labels=self.labels,
            velocity_labels=self.velocity_labels or ("speed",),
            velocity_binding=j, x_velocity_joints=xv, x_velocity_free=free,
            x_velocity_slope=slope_j, x_velocity_slopes=slope)
