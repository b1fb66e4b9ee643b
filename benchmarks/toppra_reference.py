"""toppra on the same problem, for comparisons (benchmarks, tests and notebook 04;
needs ``toppra``; not part of the package).

toppra (Pham & Pham's reachability-analysis TOPP) is given our path ``f(s)``, the
joint torque constraint through ``pinocchio.rnea`` (so its inverse dynamics are
independent of ours), and the same joint velocity and acceleration boxes.  The path
is either a callback into our ``JointPath`` (any path; ``geometry="callback"``) or,
for a spline, toppra's own ``SplineInterpolator`` built from the same knots and
waypoints with the same end condition (``geometry="spline"``: what a toppra user
writes; :func:`toppra_spline` checks that its ``q, q', q''`` equal ours).
toppra has no viscous friction term: compare with friction off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from timescale.errors import TimescaleError
from timescale.path.paths import JointPath
from timescale.planning.constraints import Limits
from timescale.robot.model import Robot

#: largest |q - q_toppra| (and the same for f', f'') allowed between our spline and
#: toppra's rebuilt one, relative to the largest |q| (|f'|, |f''|) on the path: the same
#: cubic pieces, so rounding only (a 2000-knot spline: 1e-10 relative in f'')
GEOMETRY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ToppraResult:
    """toppra's traversal time (s), solve time (s, building the constraints and the
    instance included) and its path parameterisation, as ``sdot(s)`` on its grid (for
    re-checking); ``trajectory``: its exported motion (the parametriser's object:
    ``trajectory(t, order)`` gives ``q``, ``q'``, ``q''`` at times ``t``)."""

    traversal_time: float
    solve_time: float
    grid: np.ndarray
    sdot: np.ndarray
    trajectory: Any = None


def _import_toppra():
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError as exc:  # pragma: no cover
        raise TimescaleError("toppra is not installed: pip install toppra") from exc
    ta.setup_logging("WARNING")
    return ta, algo, constraint


def toppra_spline(path: JointPath, points: int = 97):
    """toppra's ``SplineInterpolator`` through ``path``'s knots and waypoints (clamped,
    zero end slopes: our ``spline_path`` default), checked against ``path`` at
    ``points`` values of ``s`` (``q, f', f''`` within :data:`GEOMETRY_TOLERANCE`,
    relative)."""
    ta, _, _ = _import_toppra()
    if path.spline is None or path.waypoints is None:
        raise TimescaleError(f"path {path.name!r} is not a spline: use geometry='callback'")
    knots, _ = path.spline
    theirs = ta.SplineInterpolator(np.asarray(knots, float), np.asarray(path.waypoints, float),
                                   bc_type="clamped")
    s = np.linspace(path.s0, path.sf, points)
    for order, ours in enumerate(path(s)):
        ours = np.reshape(ours, (s.size, -1))
        gap = float(np.abs(ours - theirs(s, order)).max() / max(np.abs(ours).max(), 1e-300))
        if not gap <= GEOMETRY_TOLERANCE:
            raise TimescaleError(f"toppra's spline differs from ours by {gap:.3g} in "
                                 f"derivative {order}: not the same geometry")
    return theirs


def _callback_path(path: JointPath, n: int):
    ta, _, _ = _import_toppra()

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

    return _Path()


def solve_toppra(robot: Robot, path: JointPath, limits: Limits | None = None, grid: int = 1000,
                 parametrizer: str = "ParametrizeConstAccel", geometry: str = "callback",
                 toppra_path: Any = None) -> ToppraResult:
    """Run ``toppra.algorithm.TOPPRA`` with torque, velocity and acceleration constraints
    on ``grid + 1`` uniform gridpoints.  ``toppra_path``: toppra's path object, built once
    by the caller (e.g. :func:`toppra_spline`); else built here from ``geometry``."""
    _, algo, constraint = _import_toppra()
    import pinocchio as pin

    limits = limits or Limits()
    if np.any(robot.damping != 0):
        raise TimescaleError("toppra has no viscous friction: pass a robot with damping 0")
    n = robot.n
    model = robot.pinocchio_model
    data = model.createData()
    continuous = any(j.unbounded for j in robot.tree.joints)
    if toppra_path is None:
        toppra_path = toppra_spline(path) if geometry == "spline" else _callback_path(path, n)

    def inverse_dynamics(q, qd, qdd):
        qp = robot.to_pinocchio_configuration(q) if continuous else q
        return pin.rnea(model, data, qp, qd, qdd)

    t0 = time.perf_counter()
    tau = robot.torque_limits * limits.torque_scale
    cons = [constraint.JointTorqueConstraint(inverse_dynamics, np.c_[-tau, tau], np.zeros(n))]
    vmax = robot.limits.velocity
    if limits.velocity and np.isfinite(vmax).any():
        v = np.where(np.isfinite(vmax), vmax, 1e6)
        cons.append(constraint.JointVelocityConstraint(np.c_[-v, v]))
    if limits.acceleration is not None:
        acc = np.asarray(limits.acceleration, float)
        cons.append(constraint.JointAccelerationConstraint(np.c_[-acc, acc]))
    # (toppra wants them to end on its path's own interval: a spline's last knot can be
    # 1 - 1e-16 where ours is 1)
    lo, hi = (float(v) for v in toppra_path.path_interval)
    gridpoints = np.linspace(lo, hi, grid + 1)
    instance = algo.TOPPRA(cons, toppra_path, gridpoints=gridpoints, parametrizer=parametrizer)
    traj = instance.compute_trajectory(limits.start_speed, limits.end_speed)
    elapsed = time.perf_counter() - t0
    if traj is None:
        raise TimescaleError("toppra found no parameterisation")
    data = instance.problem_data
    return ToppraResult(float(traj.duration), elapsed, np.asarray(data.gridpoints, float),
                        np.asarray(data.sd_vec, float), traj)
