"""toppra on the same problem, for comparisons (benchmarks, tests and notebook 04;
needs ``toppra``; not part of the package).

toppra (Pham & Pham's reachability-analysis TOPP) is given our path ``f(s)``,
the joint torque constraint through ``pinocchio.rnea`` (so its inverse dynamics
are independent of ours), and the same joint velocity and acceleration boxes.
toppra has no viscous friction term: compare with friction off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from timescale.errors import TimescaleError
from timescale.path.paths import JointPath
from timescale.planning.constraints import Limits
from timescale.robot.model import Robot


@dataclass(frozen=True)
class ToppraResult:
    """toppra's traversal time (s), solve time (s, building the instance included) and its
    path parameterisation, as ``sdot(s)`` on its grid (for re-checking)."""

    traversal_time: float
    solve_time: float
    grid: np.ndarray
    sdot: np.ndarray


def solve_toppra(robot: Robot, path: JointPath, limits: Limits | None = None, grid: int = 1000,
                 parametrizer: str = "ParametrizeConstAccel") -> ToppraResult:
    """Run ``toppra.algorithm.TOPPRA`` with torque, velocity and acceleration constraints."""
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError as exc:  # pragma: no cover
        raise TimescaleError("toppra is not installed: pip install toppra") from exc
    import pinocchio as pin

    limits = limits or Limits()
    if np.any(robot.damping != 0):
        raise TimescaleError("toppra has no viscous friction: pass a robot with damping 0")
    ta.setup_logging("WARNING")
    n = robot.n
    model = robot.pinocchio_model
    data = model.createData()
    continuous = any(j.unbounded for j in robot.tree.joints)

    class _Path(ta.interpolator.AbstractGeometricPath):
        def __call__(self, s, order=0):
            return path(np.atleast_1d(np.asarray(s, float)))[order]

        @property
        def dof(self):
            return n

        @property
        def path_interval(self):
            return np.array([path.s0, path.sf])

        @property
        def waypoints(self):
            return None

    def inverse_dynamics(q, qd, qdd):
        qp = robot.to_pinocchio_configuration(q) if continuous else q
        return pin.rnea(model, data, qp, qd, qdd)

    tau = robot.torque_limits * limits.torque_scale
    cons = [constraint.JointTorqueConstraint(inverse_dynamics, np.c_[-tau, tau], np.zeros(n))]
    vmax = robot.limits.velocity
    if limits.velocity and np.isfinite(vmax).any():
        v = np.where(np.isfinite(vmax), vmax, 1e6)
        cons.append(constraint.JointVelocityConstraint(np.c_[-v, v]))
    if limits.acceleration is not None:
        acc = np.asarray(limits.acceleration, float)
        cons.append(constraint.JointAccelerationConstraint(np.c_[-acc, acc]))
    gridpoints = np.linspace(path.s0, path.sf, grid + 1)
    t0 = time.perf_counter()
    instance = algo.TOPPRA(cons, _Path(), gridpoints=gridpoints, parametrizer=parametrizer)
    traj = instance.compute_trajectory(limits.start_speed, limits.end_speed)
    elapsed = time.perf_counter() - t0
    if traj is None:
        raise TimescaleError("toppra found no parameterisation")
    data = instance.problem_data
    return ToppraResult(float(traj.duration), elapsed, np.asarray(data.gridpoints, float),
                        np.asarray(data.sd_vec, float))
