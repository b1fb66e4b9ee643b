"""What the planner benchmark measures with outside tools (not part of the package):

* :func:`motion_ratio`: the largest limit ratio of an exported motion - any tool's -
  by Pinocchio: ``q(t), q'(t), q''(t)`` read from the tool's own trajectory object at
  dense times, torques by ``pinocchio.rnea`` point by point (plus the robot's viscous
  friction ``D q'``), joint velocities from ``q'``;
* :class:`DrakeToppra`: Drake's ``Toppra`` (C++, ``pip install drake``; optional:
  :func:`drake_available`) on the same URDF, path and limits.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from timescale.errors import TimescaleError
from timescale.path.paths import JointPath
from timescale.planning.constraints import Limits
from timescale.robot.model import Robot

#: points per cell of the tool's own time grid (where its s'' is smooth), as fractions
#: of the cell: both ends (a hair inside: s'' jumps at the nodes) and three between
CELL_FRACTIONS = np.array([1e-9, 0.25, 0.5, 0.75, 1.0 - 1e-9])
#: the cells with the largest sampled ratio are then sampled again at this many points
REFINE_CELLS = 64
REFINE_POINTS = 64
#: "away from the ends": cells at least this fraction of the path's length from both ends
ENDS = 0.01

Motion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def _ratios(robot: Robot, torque_max: np.ndarray, velocity_max: np.ndarray, motion: Motion,
            t: np.ndarray) -> np.ndarray:
    """Per time ``t`` (M,), the largest of ``|tau_i| / tau_max_i`` and ``|q'_i| / v_i``."""
    q, qd, qdd = (np.reshape(v, (t.size, robot.n)) for v in motion(t))
    model = robot.pinocchio_model
    data = model.createData()
    qp = robot.to_pinocchio_configuration(q)
    tau = np.empty_like(q)
    for k in range(t.size):
        tau[k] = pin.rnea(model, data, qp[k], qd[k], qdd[k])
    tau += robot.damping * qd
    r = np.abs(tau) / torque_max
    if np.isfinite(velocity_max).any():
        r = np.maximum(r, np.abs(qd) / velocity_max)
    return r.max(axis=1)


def motion_ratio(robot: Robot, torque_max: np.ndarray, velocity_max: np.ndarray,
                 motion: Motion, node_t: np.ndarray, node_s: np.ndarray,
                 ends: float = ENDS) -> tuple[float, float]:
    """The largest torque or joint-velocity ratio (1 = on the limit) of ``motion``
    (``t`` (M,) -> ``q, q', q''`` (M, n)), sampled in every cell of its time grid
    ``node_t`` (increasing, s; ``node_s``: the same nodes' path parameters) at
    :data:`CELL_FRACTIONS`, then densely in the :data:`REFINE_CELLS` worst cells: over
    the whole motion, and over the cells at least ``ends`` of the path's length from
    both of its ends (where a path leaving or reaching rest with ``f' = 0`` has zero
    inertia along it)."""
    t0, dt = node_t[:-1], np.diff(node_t)
    span = node_s[-1] - node_s[0]
    inner = (node_s[:-1] >= node_s[0] + ends * span) & (node_s[1:] <= node_s[-1] - ends * span)
    keep = dt > 0
    t0, dt, inner = t0[keep], dt[keep], inner[keep]
    r = _ratios(robot, torque_max, velocity_max, motion,
                (t0[:, None] + CELL_FRACTIONS * dt[:, None]).ravel())
    per_cell = r.reshape(t0.size, CELL_FRACTIONS.size).max(axis=1)
    inner_cell = np.where(inner, per_cell, -np.inf)
    worst = np.union1d(np.argsort(per_cell)[-REFINE_CELLS:],
                       np.argsort(inner_cell)[-REFINE_CELLS:])
    fine = np.linspace(0.0, 1.0, REFINE_POINTS + 2)[1:-1]
    again = _ratios(robot, torque_max, velocity_max, motion,
                    (t0[worst, None] + fine * dt[worst, None]).ravel())
    again = again.reshape(worst.size, fine.size).max(axis=1)
    per_cell[worst] = np.maximum(per_cell[worst], again)
    return float(per_cell.max()), float(per_cell[inner].max(initial=0.0))


# -- Drake --------------------------------------------------------------------------
def drake_available() -> bool:
    """True where ``pydrake`` imports (``pip install drake``)."""
    try:
        import pydrake.multibody.optimization  # noqa: F401
    except ImportError:
        return False
    return True


def _drake_urdf(robot: Robot) -> str:
    """The robot's URDF for Drake: no geometry (meshes are not needed for dynamics), no
    joint damping (toppra and Drake's Toppra have no viscous term), and every moving
    joint the robot does not plan (the Panda's fingers, locked at 0) fixed."""
    root = ET.parse(robot.source).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for joint in root.iter("joint"):
        if joint.get("type") != "fixed" and joint.get("name") not in robot.joint_names:
            joint.set("type", "fixed")
            for tag in ("mimic", "limit", "axis", "dynamics"):
                for e in joint.findall(tag):
                    joint.remove(e)
        for e in joint.findall("dynamics"):
            e.set("damping", "0")
            e.set("friction", "0")
    for tag in ("transmission", "gazebo"):
        for e in root.findall(tag):
            root.remove(e)
    for joint in root.iter("joint"):
        for e in joint.findall("safety_controller"):  # (Drake warns it ignores them)
            joint.remove(e)
    return ET.tostring(root, encoding="unicode")


class DrakeToppra:
    """Drake's ``Toppra`` for one robot: its ``MultibodyPlant`` from the robot's URDF
    (:func:`_drake_urdf`), checked against Pinocchio (the same joints in the same order,
    the same inverse dynamics at random states to 1e-9 relative)."""

    def __init__(self, robot: Robot) -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        if robot.source is None or not str(robot.source).endswith(".urdf"):
            raise TimescaleError(f"robot {robot.name!r} has no URDF for Drake")
        plant = MultibodyPlant(time_step=0.0)
        parser = Parser(plant)
        parser.package_map().PopulateFromRosPackagePath()
        (instance,) = parser.AddModelsFromString(_drake_urdf(robot), "urdf")
        base = plant.get_body(plant.GetBodyIndices(instance)[0])
        try:  # the root on the world (the ur5's URDF welds its own to a "world" link)
            plant.WeldFrames(plant.world_frame(), base.body_frame())
        except RuntimeError:
            pass
        plant.Finalize()
        if plant.num_positions() != robot.n:
            raise TimescaleError(f"Drake's {robot.name} has {plant.num_positions()} positions, "
                                 f"ours {robot.n}")
        self.robot, self.plant = robot, plant
        self.context = plant.CreateDefaultContext()
        self._check_dynamics()

    def _check_dynamics(self) -> None:
        from pydrake.multibody.tree import MultibodyForces

        robot, plant, ctx = self.robot, self.plant, self.context
        model = robot.pinocchio_model
        data = model.createData()
        rng = np.random.default_rng(3)
        forces = MultibodyForces(plant)
        for _ in range(3):
            q, v, a = (rng.uniform(-1, 1, robot.n) for _ in range(3))
            plant.SetPositions(ctx, q)
            plant.SetVelocities(ctx, v)
            plant.CalcForceElementsContribution(ctx, forces)
            theirs = plant.CalcInverseDynamics(ctx, a, forces)
            ours = pin.rnea(model, data, robot.to_pinocchio_configuration(q[None])[0], v, a)
            gap = float(np.abs(theirs - ours).max() / np.abs(ours).max())
            if not gap <= 1e-9:
                raise TimescaleError(f"Drake's {robot.name} inverse dynamics differ from "
                                     f"Pinocchio's by {gap:.3g} (relative)")

    def drake_path(self, path: JointPath):
        """Drake's C2 cubic through ``path``'s knots and waypoints (clamped, zero end
        slopes), checked against ``path`` at 97 values of ``s`` (1e-9 relative)."""
        from pydrake.trajectories import PiecewisePolynomial

        knots, _ = path.spline
        wp = np.asarray(path.waypoints, float)
        zero = np.zeros((self.robot.n, 1))
        theirs = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            np.asarray(knots, float), wp.T, zero, zero)
        s = np.linspace(float(knots[0]), float(knots[-1]), 97)
        for order, ours in enumerate(path(s)):
            ours = np.reshape(ours, (s.size, -1))
            got = np.array([theirs.EvalDerivative(v, order)[:, 0] for v in s])
            gap = float(np.abs(ours - got).max() / max(np.abs(ours).max(), 1e-300))
            if not gap <= 1e-9:
                raise TimescaleError(f"Drake's spline differs from ours by {gap:.3g} in "
                                     f"derivative {order}")
        return theirs

    def solve(self, drake_path, limits: Limits, grid: int = 1000) -> tuple[float, float]:
        """Drake's traversal time (s) and solve time (s, the problem built and solved) on
        ``grid + 1`` uniform gridpoints, torque and joint-velocity limits."""
        from pydrake.multibody.optimization import Toppra

        if limits.acceleration is not None:
            raise TimescaleError("the Drake column runs torque + velocity limits only")
        robot = self.robot
        t0 = time.perf_counter()
        gridpoints = np.linspace(drake_path.start_time(), drake_path.end_time(), grid + 1)
        problem = Toppra(drake_path, self.plant, gridpoints)
        tau = robot.torque_limits * limits.torque_scale
        problem.AddJointTorqueLimit(-tau, tau)
        if limits.velocity:
            v = np.where(np.isfinite(robot.limits.velocity), robot.limits.velocity, 1e6)
            problem.AddJointVelocityLimit(-v, v)
        s_of_t = problem.SolvePathParameterization(limits.start_speed, limits.end_speed)
        elapsed = time.perf_counter() - t0
        if s_of_t is None:
            raise TimescaleError("Drake's Toppra found no parameterisation")
        return float(s_of_t.end_time() - s_of_t.start_time()), elapsed

