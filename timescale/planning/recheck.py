"""Dense re-check of a trajectory, independent of the planner.

It reads what the user gets: the :class:`~timescale.planning.trajectory.NominalTrajectory`
evaluates ``q = f(s)``, ``q' = f'(s) s'`` and ``q'' = f'(s) s'' + f''(s) s'^2`` with
``s' = sqrt(x(s))`` and ``s'' = (1/2) dx/ds`` of the profile's own cubic (the same
numbers its CSV and npz files hold), and inverse dynamics of that motion (plus
viscous friction ``D q'``), not the path-projected coefficients the planners used,
gives the torques: with ``dynamics="pinocchio"``, ``pinocchio.rnea`` point by point
(the tests' choice: nothing of ours in it); with ``"compiled"`` (``plan()``'s default),
the robot's own inverse dynamics in generated C, batched - several times faster, checked
against Pinocchio to 1e-9 by ``tests/test_dynamics_vs_pinocchio.py`` (a parametric
projection - a variant that compiles nothing - and one on CasADi's virtual machine are
checked by Pinocchio either way).  It reports the largest ``|tau_i| / tau_max_i``,
``|q'_i| / qd_max_i`` and ``|q''_i| / qdd_max_i`` and where they occur.

Points (:func:`check_points`): every node of the profile from both sides (where ``s''``
jumps), five inside every cell (at 0.05, 0.25, 0.5, 0.75 and 0.95 of it, however short:
the planner inserts cells at crossings), and ``factor`` times the planner's cells uniform
in ``s`` (:data:`~timescale.tolerances.DENSE_CHECK_FACTOR`, 10, by default).

Inside :func:`~timescale.planning.planner.plan` the phase-plane profile comes certified:
:mod:`~timescale.planning.admissibility` has held every limit, with the planner's rows, at
eight points of every grid cell (13 in each cell the planner inserted or that slides along
the limit curve), both one-sided ends included, and bounded each cubic between them.  What
it did not check is that those rows are the robot's dynamics on the motion the user gets:
the trajectory's ``q, q', q''`` from ``f`` and the cubic, and an inverse dynamics of its
own.  That is an identity at every ``s`` when the code is right, and where it is wrong it
is wrong on a whole spline piece or profile cell (a piece's coefficients, a cell's cubic,
the side read at a node), not at an isolated ``s``: so ``plan()`` re-checks with
``factor`` :data:`~timescale.tolerances.PLAN_CHECK_FACTOR` (0): every cell at its five
points and every node from both sides, about 7 points a profile cell (7-8 k on the default
grid of 1000 cells, against 18-22 k with the uniform points).  The breakpoints of the path
are nodes, so every piece of ``f`` is read inside and at both ends; the points at 0.05
and 0.95 lie between the certificate's own, next to the nodes where a cubic bends most.
The uniform points would re-sample, at about the certificate's density, what the
certificate has already bounded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import TimescaleError
from ..tolerances import DENSE_CHECK_FACTOR
from .constraint_kinds import Motion
from .constraints import PathConstraints
from .profile import PathProfile
from .trajectory import NominalTrajectory


@dataclass(frozen=True)
class DenseCheck:
    """Largest limit ratios of a plan on a dense grid (1 = exactly at the limit).

    ``max_torque_ratio`` and ``worst_torque_s`` (where, and ``worst_torque_joint``);
    ``max_velocity_ratio`` and ``max_acceleration_ratio`` (None where there is no such
    limit: ``null`` in a JSON report);
    ``points``: how many (s, side) points were checked; ``others``: per extra
    constraint (a tool speed, ...), its largest ratio, by label.
    """

    max_torque_ratio: float
    worst_torque_s: float
    worst_torque_joint: str
    max_velocity_ratio: float | None
    max_acceleration_ratio: float | None
    points: int
    others: dict = field(default_factory=dict)

    @property
    def max_ratio(self) -> float:
        return max([self.max_torque_ratio, *(r for r in (
            self.max_velocity_ratio, self.max_acceleration_ratio) if r is not None),
            *self.others.values()])

    def as_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in self.__dict__.items()}


def check_points(profile: PathProfile, factor: int = DENSE_CHECK_FACTOR
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``s`` values (uniform, ``factor`` x the planner's cells, none for 0; at 0.05, 0.25,
    0.5, 0.75 and 0.95 of every cell) and every node, and per value the side it is read
    from: nodes twice (left and right), others once."""
    uniform = (np.linspace(profile.s0, profile.sf, factor * profile.grid + 1) if factor > 0
               else np.empty(0))
    # and inside every cell, however short (the planner inserts cells at crossings)
    own = (profile.s[:-1, None] + np.array([0.05, 0.25, 0.5, 0.75, 0.95])
           * profile.h[:, None]).ravel()
    inner = np.unique(np.concatenate([uniform, own]))
    inner = inner[~np.isin(inner, profile.s)]
    s = np.concatenate([inner, profile.s, profile.s])
    left = np.concatenate([np.zeros(inner.size, bool), np.ones(profile.s.size, bool),
                           np.zeros(profile.s.size, bool)])
    return s, left


#: How :func:`dense_check` evaluates the torques (see the module docstring).
DYNAMICS = ("compiled", "pinocchio")


def dense_check(constraints: PathConstraints, trajectory: NominalTrajectory | PathProfile,
                factor: int = DENSE_CHECK_FACTOR, dynamics: str = "pinocchio") -> DenseCheck:
    """Check a trajectory (or a profile on ``constraints``' path) against the limits;
    ``dynamics``: ``"pinocchio"`` or ``"compiled"`` (see the module docstring)."""
    if dynamics not in DYNAMICS:
        raise TimescaleError(f"dynamics {dynamics!r}: expected one of {', '.join(DYNAMICS)}")
    if isinstance(trajectory, PathProfile):
        trajectory = NominalTrajectory(constraints.dynamics, trajectory)
    profile = trajectory.profile
    robot = constraints.dynamics.robot
    s, left = check_points(profile, factor)
    right = trajectory.at_s(s[~left], side="right", with_time=False, with_torque=False)
    lft = trajectory.at_s(s[left], side="left", with_time=False, with_torque=False)
    q = np.vstack([right.q, lft.q])
    qd = np.vstack([right.qd, lft.qd])
    qdd = np.vstack([right.qdd, lft.qdd])
    where = np.concatenate([s[~left], s[left]])
    projected = constraints.dynamics
    if dynamics == "compiled" and projected.compiled and not projected.parametric:
        tau = robot.inverse_dynamics(q, qd, qdd)
    else:
        model = robot.pinocchio_model
        data = model.createData()
        qp = robot.to_pinocchio_configuration(q)
        tau = np.empty_like(q)
        for k in range(where.size):
            tau[k] = pin.rnea(model, data, qp[k], qd[k], qdd[k])
    tau = tau + robot.damping * qd
    motion = Motion(where, q, qd, qdd, tau)
    ratio = np.abs(tau) / constraints.torque_max
    k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    worst: dict[str, float | None] = {"velocity": None, "acceleration": None}
    others = {}
    for kind in constraints.kinds:
        if kind.kind == "torque":
            continue
        r = kind.check(robot, motion)
        if r.size == 0:
            continue
        if kind.kind in worst and kind not in constraints.extra:
            worst[kind.kind] = max(worst[kind.kind] or 0.0, float(r.max()))
        else:
            for label, column in zip(kind.labels, r.T):
                others[label] = float(column.max())
    return DenseCheck(float(ratio[k, j]), float(where[k]), robot.joint_names[j],
                      worst["velocity"], worst["acceleration"], where.size, others)
