"""Re-planning the rest of a path: the minimum-time profile of a (re-estimated) model from
a state ``(s, s')`` to the path's end, on the nominal plan's own grid.

Algorithm 3 (:mod:`timescale.simulation.adaptive`) re-plans with every new estimate, and
``export-c --algorithm alg3`` exports the same re-planner in C
(:mod:`timescale.export.replanner`).  :class:`Replanner` fixes what the nominal plan fixed
(the path, the limits, the extra constraints, the grid's nodes); :func:`replan` is one
re-plan.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..projection import ProjectedDynamics
from ..tolerances import GRID_MIN_GAP
from .admissibility import SubGrid
from .constraints import PathConstraints
from .grid_nodes import plan_grid
from .phase_plane import _solve
from .profile import PathProfile


class Replanner:
    """The minimum-time profile of an estimated model from a state ``(s, s')`` to the end.

    It re-uses what the nominal plan fixed: the path, the limits (the torque limits times
    ``headroom``), the extra constraints, the zero-inertia tolerance and the grid's nodes
    (from ``s`` on; the zero-inertia points and the speed-limit corners among them).  The
    profile is the sweeps' (:func:`timescale.planning.phase_plane._solve`), not certified
    between the nodes: it is a reference for the on-line loop, whose bounds hold the
    torques at every instant, not a trajectory handed out.

    Args:
        constraints: the nominal plan's constraints (its robot, path and limits).
        grid: the nominal plan's number of cells.
        headroom: the fraction (0, 1] of the torque limits a re-plan may use.
    """

    def __init__(self, constraints: PathConstraints, grid: int, headroom: float) -> None:
        self.constraints = constraints
        self.robot, self.path = constraints.dynamics.robot, constraints.dynamics.path
        self.eps = constraints.zero_inertia_eps
        self.nodes = plan_grid(constraints, grid)   # the nominal plan's first grid
        self.limits = dataclasses.replace(
            constraints.limits, torque_scale=constraints.limits.torque_scale * headroom)
        self.min_cell = GRID_MIN_GAP * (self.path.sf - self.path.s0) / grid

    def profile(self, theta: np.ndarray, damping: np.ndarray, s: float,
                sd: float) -> PathProfile | None:
        """The profile on ``[s, sf]`` starting at ``s' = sd`` (1/s; or at the highest speed
        from which the model can still stop in time, if lower) of the model whose links'
        inertial parameters are ``theta`` (n * 10,) and viscous friction ``damping`` (n,);
        None within 3 cells of the end (nothing left to re-plan)."""
        later = self.nodes[self.nodes > s + self.min_cell]
        if later.size < 3:
            return None
        dyn = ProjectedDynamics(self.robot, self.path, parametric=True,
                                parameters=(theta, damping))
        lim = dataclasses.replace(self.limits, start_speed=max(float(sd), 0.0))
        cons = PathConstraints(dyn, lim, self.constraints.extra)
        sub = SubGrid.build(np.concatenate([[s], later]), 2)
        return _solve(sub, cons.rows(sub.points), self.eps, cons, clamp_start=True)


def replan(constraints: PathConstraints, s: float, sdot: float, *, grid: int = 1000,
           headroom: float = 1.0, theta: np.ndarray | None = None,
           damping: np.ndarray | None = None) -> PathProfile | None:
    """One re-plan: the minimum-time profile from ``(s, sdot)`` (path units, 1/s) to the
    path's end under ``constraints`` (a nominal plan's: ``plan(...).constraints``), on that
    plan's ``grid`` from ``s`` on, with the torque limits times ``headroom``, for the model
    of links' inertial parameters ``theta`` (n * 10,) and friction ``damping`` (n,)
    (default: the constraints' robot's own).  None within 3 cells of the end.  Not
    certified between the nodes (a reference for the on-line loop)."""
    robot = constraints.dynamics.robot
    theta = robot.tree.inertial_parameters() if theta is None else np.asarray(theta, float)
    damping = robot.damping if damping is None else np.asarray(damping, float)
    return Replanner(constraints, grid, headroom).profile(theta, damping, s, sdot)
