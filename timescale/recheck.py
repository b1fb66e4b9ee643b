"""Dense re-check of a plan, independent of the planner.

The robot's inverse dynamics are re-evaluated by **Pinocchio** (``pinocchio.rnea``
plus viscous friction ``D q'``), not by the CasADi expressions the planners
used, at the planned motion on a grid finer than the planner's:

    q = f(s),  q' = f'(s) s',  q'' = f'(s) s'' + f''(s) s'^2,

with ``s'(s)`` and ``s''(s)`` read from the profile itself (so between the
planner's nodes too).  It reports the largest ``|tau_i| / tau_max_i``,
``|q'_i| / qd_max_i`` and ``|q''_i| / qdd_max_i`` and where they occur.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .constraints import PathConstraints
from .profile import PathProfile
from .tolerances import DENSE_CHECK_FACTOR


@dataclass(frozen=True)
class DenseCheck:
    """Largest limit ratios of a plan on a dense grid (1 = exactly at the limit).

    ``max_torque_ratio`` and ``worst_torque_s`` (where, and ``worst_torque_joint``);
    ``max_velocity_ratio`` and ``max_acceleration_ratio`` (0 where no such limit);
    ``points``: how many values of ``s`` were checked.
    """

    max_torque_ratio: float
    worst_torque_s: float
    worst_torque_joint: str
    max_velocity_ratio: float
    max_acceleration_ratio: float
    points: int

    @property
    def max_ratio(self) -> float:
        return max(self.max_torque_ratio, self.max_velocity_ratio, self.max_acceleration_ratio)

    def as_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in self.__dict__.items()}


def dense_check(constraints: PathConstraints, profile: PathProfile,
                factor: int = DENSE_CHECK_FACTOR) -> DenseCheck:
    """Check ``profile`` against the limits on ``factor`` x the planner's cells.

    The grid is uniform in ``s`` and contains the profile's own nodes.
    """
    robot = constraints.dynamics.robot
    path = constraints.dynamics.path
    s = np.unique(np.concatenate([np.linspace(path.s0, path.sf, factor * profile.grid + 1),
                                  profile.s]))
    f, fd, fdd = path(s)
    x, dx = profile.x(s)
    sd, sdd = np.sqrt(x), 0.5 * dx
    qd = fd * sd[:, None]
    qdd = fd * sdd[:, None] + fdd * x[:, None]
    model = robot.pinocchio_model
    data = model.createData()
    qp = robot.to_pinocchio_configuration(f)
    tau = np.empty_like(f)
    for k in range(s.size):
        tau[k] = pin.rnea(model, data, qp[k], qd[k], qdd[k])
    tau += robot.damping * qd
    ratio = np.abs(tau) / constraints.torque_max
    k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    vmax = constraints.velocity_max
    vel = float(np.max(np.abs(qd[:, np.isfinite(vmax)]) / vmax[np.isfinite(vmax)])) \
        if np.isfinite(vmax).any() else 0.0
    amax = constraints.acceleration_max
    acc = float(np.max(np.abs(qdd) / amax)) if amax is not None else 0.0
    return DenseCheck(float(ratio[k, j]), float(s[k]), robot.joint_names[j], vel, acc, s.size)
