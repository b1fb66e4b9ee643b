"""The robot's dynamics projected onto a path: ``a1..a4(s)`` of paper eq. (2).

Along ``q = f(s)``, with ``q' = f'(s) s'`` and ``q'' = f'(s) s'' + f''(s) s'^2``,

    a1(s) s'' + a2(s) s'^2 + a3(s) s' + a4(s) = tau                       (2)

    a1 = M(f) f'                      (inertia along the path)
    a2 = M(f) f'' + c(f, f')          (quadratic velocity term)
    a3 = D f'                         (viscous friction, kept separate)
    a4 = g(f)                         (gravity)

The rigid-body terms come from inverse dynamics alone (toppra's trick, done
symbolically, with gravity dropped where it would cancel): ``a4 = ID(f, 0, 0)``,
``a1 = ID_0(f, 0, f')``, ``a2 = ID_0(f, f', f'')`` with ``ID_0`` inverse dynamics
without gravity; common subexpressions are shared (``casadi.cse``).  Compiled, they
are a function of the robot alone, ``(f, f', f'') -> a1..a4``: the path enters as
numbers.

:class:`ProjectedDynamics` is the one seam between the robot and everything
after it: planners, the on-line scaler and the generated C read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import TimescaleError
from .path.paths import JointPath
from .robot.model import Robot


@dataclass(frozen=True)
class PathSample:
    """JointPath and projected dynamics on a grid of N values of ``s``.

    ``q, dq, ddq``: ``f, f', f''`` (N, n).  ``a1..a4``: coefficients of eq. (2)
    (N, n), in torque units per (1/s^2, 1/s^2, 1/s, 1) of ``s''``, ``s'^2``, ``s'``, 1.
    """

    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    a3: np.ndarray
    a4: np.ndarray

    def torque(self, sd: np.ndarray, sdd: np.ndarray) -> np.ndarray:
        """Joint torques (N, n) of eq. (2) for path speed ``sd`` and acceleration ``sdd`` (N,)."""
        sd = np.asarray(sd, float)[:, None]
        sdd = np.asarray(sdd, float)[:, None]
        return self.a1 * sdd + self.a2 * sd**2 + self.a3 * sd + self.a4


class ProjectedDynamics:
    """``a1..a4(s)`` of a robot along a path, symbolic and compiled.

    The compiled part depends on the robot alone: ``(q, q', q'') -> a1..a4`` with
    ``q' = f'`` and ``q'' = f''`` (:meth:`timescale.robot.model.Robot.projection`); the path
    enters as numbers, ``f, f', f''`` at the sampled ``s`` (a spline evaluates itself
    from its knots and coefficients).  So a new path compiles nothing.

    Args:
        robot: the robot (its model gives M, c, g, D and the torque limits).
        path: the path; it must fit the robot (dimension, position limits).
        compiled: evaluate numbers through generated C (cached on disk); if
            False, through CasADi's virtual machine.
        cache_dir: compiled-library cache folder (default
            :func:`timescale.codegen.compile.cache_dir`).
        parametric: evaluate through the tree's parametric projection
            (:meth:`~timescale.robot.model.Robot.parametric_projection`): a variant of a robot
            (payload, inertia, friction) then compiles nothing.
        parameters: with ``parametric``, the links' inertial parameters and the friction
            ``(theta, D)`` to evaluate at (default: the robot's own) - an estimated model
            (Algorithm 3's re-plans).
    """

    def __init__(self, robot: Robot, path: JointPath, *, compiled: bool = True,
                 cache_dir: str | Path | None = None, parametric: bool = False,
                 parameters: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        if parameters is not None and not parametric:
            raise TimescaleError("ProjectedDynamics: parameters need parametric=True")
        path.check_fits(robot)
        self.robot, self.path, self.n = robot, path, robot.n
        self.compiled, self.parametric = compiled, parametric
        if parametric:  # one function for every variant of the robot's tree
            shared = robot.parametric_projection(compiled=compiled, cache_dir=cache_dir)
            theta, damping = ((robot.tree.inertial_parameters(), robot.damping)
                              if parameters is None else
                              (np.asarray(parameters[0], float), np.asarray(parameters[1], float)))

            def batch(q, dq, ddq):
                return shared(q, dq, ddq, theta, damping)
            self._batch = batch
        else:
            self._batch = robot.projection(compiled=compiled, cache_dir=cache_dir)

    def __repr__(self) -> str:
        return f"ProjectedDynamics(robot={self.robot.name!r}, path={self.path.name!r})"

    @property
    def s0(self) -> float:
        return self.path.s0

    @property
    def sf(self) -> float:
        return self.path.sf

    def symbolic(self, s: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """``a1, a2, a3, a4`` as SX expressions (n,) of the symbol ``s``."""
        f, fd, fdd = self.path.symbolic(s)
        return tuple(self.robot.projection_function()(f, fd, fdd))

    def sample(self, s: np.ndarray | float) -> PathSample:
        """JointPath and coefficients at the values ``s`` (N,), in one batched call."""
        s = np.atleast_1d(np.asarray(s, dtype=float)).reshape(-1)
        if s.size == 0:
            raise TimescaleError("sample needs at least one value of s")
        lo, hi = self.path.s0, self.path.sf
        if np.any(~np.isfinite(s)) or s.min() < lo - 1e-12 or s.max() > hi + 1e-12:
            raise TimescaleError(
                f"s must lie in [{lo:g}, {hi:g}], got values in [{s.min():g}, {s.max():g}]")
        q, dq, ddq = (np.ascontiguousarray(v.reshape(s.size, self.n)) for v in self.path(s))
        a1, a2, a3, a4 = self._batch(q, dq, ddq)
        return PathSample(s, q, dq, ddq, *(np.reshape(a, (s.size, self.n))
                                           for a in (a1, a2, a3, a4)))


def project(robot: Robot, path: JointPath, *, compiled: bool = True,
            cache_dir: str | Path | None = None, parametric: bool = False
            ) -> ProjectedDynamics:
    """Project ``robot``'s dynamics onto ``path``: the :class:`ProjectedDynamics` of eq. (2)."""
    return ProjectedDynamics(robot, path, compiled=compiled, cache_dir=cache_dir,
                             parametric=parametric)
