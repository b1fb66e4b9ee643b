"""The robot object: limits, friction and symbolic dynamics of one arm.

A :class:`Robot` wraps an immutable copy of a ``pinocchio.Model`` (the
kinematic tree and inertias) and builds from it, as CasADi SX functions, the
terms of

    M(q) q'' + c(q, q') + D q' + g(q) = tau                         (paper eq. 1)

with ``c`` the Coriolis/centrifugal term, ``D = diag(damping)`` viscous
friction.  Every method takes CasADi symbols (and returns symbols) or numpy
arrays of shape ``(n,)`` or ``(N, n)`` (and returns arrays, batched in one call).

Units are SI (rad, m, s, N m, N) for URDF arms; the paper's lab robot uses its
own signal units (volts), as eq. (25) does.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ..codegen import batch
from ..codegen.batch import BatchFunction, dense_function
from ..codegen.compile import c_identifier as _c_name
from ..codegen.compile import compile_functions, compile_recipe, source_hash
from ..errors import RobotModelError
from ..tolerances import MIN_MASS_MATRIX_EIGENVALUE
from . import rigid_body, spatial
from .rigid_body import KinematicTree

ArrayOrSymbol = Any


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, each an array of shape (n,).

    ``torque`` is the symmetric box ``|tau_i| <= torque_i`` (N m or N).
    ``velocity`` is ``|q'_i| <= velocity_i`` (``inf`` where the model has none).
    ``lower`` and ``upper`` are position limits (``-inf``/``inf`` where none).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray


#: parametric projections by kinematic-tree structure (shared by every variant of a robot)
_PARAMETRIC_PROJECTIONS: dict[tuple, Any] = {}

#: The robot's compiled functions (:attr:`Robot.functions`), in library order.
ROBOT_FUNCTIONS = ("inverse_dynamics", "mass_matrix", "bias", "gravity", "friction",
                   "forward_dynamics")


class Robot:
    """A robot arm with 1-DoF joints, its limits, viscous friction and symbolic dynamics.

    Build one with :func:`timescale.load_robot`; derive model variations (the
    "true plant" of a study) with :meth:`with_scaled_inertia`,
    :meth:`with_payload`, :meth:`with_friction`, :meth:`with_torque_limits`.
    Each returns a new robot and leaves this one untouched.
    """

    def __init__(
        self,
        name: str,
        model: pin.Model,
        limits: JointLimits,
        damping: np.ndarray,
        description: str = "",
        source: str = "",
        units: str | None = None,
    ) -> None:
        self.name = name
        self._model = pin.Model(model)
        self.tree = KinematicTree.from_pinocchio(self._model)
        self.n = self.tree.n
        self.joint_names: tuple[str, ...] = tuple(j.name for j in self.tree.joints)
        self.limits = _checked_limits(limits, self.n, name, self.joint_names)
        self.damping = _vector(damping, self.n, "damping", name)
        if np.any(self.damping < 0):
            raise RobotModelError(f"robot {name!r}: negative damping {self.damping.tolist()}")
        self.description = description
        self.source = source
        self.units = units
        self._projections: dict = {}
        self._check_inertias()

    # -- identity ------------------------------------------------------------
    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.n}, joints={list(self.joint_names)})"

    @property
    def joint_units(self) -> list[str]:
        """Per joint, the unit of its coordinate: ``units`` if the robot has one (the lab
        robot's signals are volts), else rad (revolute) or m (prismatic)."""
        return [self.units or ("m" if j.kind == "prismatic" else "rad")
                for j in self.tree.joints]

    @property
    def pinocchio_model(self) -> pin.Model:
        """A copy of the Pinocchio model (tree, inertias): for independent numeric checks."""
        return pin.Model(self._model)

    @property
    def torque_limits(self) -> np.ndarray:
        """``tau_max`` (n,): the box ``-tau_max <= tau <= tau_max``."""
        return self.limits.torque.copy()

    def to_pinocchio_configuration(self, q: np.ndarray) -> np.ndarray:
        """Map joint angles (n,) or (N, n) to Pinocchio configurations (nq,) or (N, nq).

        Continuous joints become ``(cos q, sin q)``; the others are copied.
        """
        q = np.asarray(q, dtype=float)
        cols = []
        for i, j in enumerate(self.tree.joints):
            if j.unbounded:
                cols += [np.cos(q[..., i]), np.sin(q[..., i])]
            else:
                cols.append(q[..., i])
        return np.stack(cols, axis=-1)

    # -- symbolic functions ----------------------------------------------------
    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        """The CasADi SX functions of the dynamics, by name (for compilation)."""
        n = self.n
        q, v, a, tau = (ca.SX.sym(s, n) for s in ("q", "v", "a", "tau"))
        zero = ca.SX.zeros(n)
        D = ca.DM(self.damping)
        friction = D * v
        tag = _c_name(self.name)
        return {
            "inverse_dynamics": dense_function(
                f"{tag}_inverse_dynamics", [q, v, a], [ca.cse(self.tree.rnea(q, v, a))],
                ["q", "v", "a"], ["tau"]),
            "mass_matrix": dense_function(
                f"{tag}_mass_matrix", [q], [ca.cse(self.tree.crba(q))], ["q"], ["M"]),
            "bias": dense_function(
                f"{tag}_bias", [q, v], [ca.cse(self.tree.rnea(q, v, zero))], ["q", "v"], ["b"]),
            "gravity": dense_function(
                f"{tag}_gravity", [q], [ca.cse(self.tree.rnea(q, zero, zero))], ["q"], ["g"]),
            "friction": dense_function(
                f"{tag}_friction", [q, v], [friction], ["q", "v"], ["tau_f"]),
            "forward_dynamics": dense_function(
                f"{tag}_forward_dynamics", [q, v, tau],
                [ca.cse(self.tree.aba(q, v, tau - friction))], ["q", "v", "tau"], ["a"]),
        }

    def projection_function(self) -> ca.Function:
        """``(q, q', q'') -> a1, a2, a3, a4`` (each (n,)): the coefficients of paper eq. (2)
        at a path point with ``f = q``, ``f' = q'``, ``f'' = q''`` (SX, dense)."""
        return self._projection_sx

    @cached_property
    def _projection_sx(self) -> ca.Function:
        n = self.n
        f, fd, fdd = (ca.SX.sym(name, n) for name in ("f", "fd", "fdd"))
        zero = ca.SX.zeros(n)
        a4 = self.tree.rnea(f, zero, zero)
        a1 = self.tree.rnea(f, zero, fd, gravity=False)
        a2 = self.tree.rnea(f, fd, fdd, gravity=False)
        a3 = ca.DM(self.damping) * fd
        return dense_function(f"{_c_name(self.name)}_projection", [f, fd, fdd],
                              list(ca.cse([a1, a2, a3, a4])), ["f", "df_ds", "d2f_ds2"],
                              ["a1", "a2", "a3", "a4"])

    def projection(self, compiled: bool = True, cache_dir=None) -> BatchFunction:
        """:meth:`projection_function` as a numeric evaluator: generated C (compiled once
        per robot, cached on disk) or CasADi's virtual machine."""
        key = (compiled, None if cache_dir is None else str(cache_dir))
        if key not in self._projections:
            if compiled:
                fn = compile_recipe(lambda: [self._projection_sx],
                                    [f"{_c_name(self.name)}_projection"],
                                    f"projection_{_c_name(self.name)}", self._recipe(),
                                    directory=cache_dir)[0]
            else:
                fn = self._projection_sx
            self._projections[key] = BatchFunction(fn)
        return self._projections[key]

    def parametric_projection_function(self) -> ca.Function:
        """``(q, q', q'', theta, D) -> a1..a4`` as an SX function (dense): the
        :meth:`projection_function` of every robot of this kinematic tree, with the links'
        inertial parameters ``theta``
        (:meth:`~timescale.robot.rigid_body.KinematicTree.inertial_parameters`) and the viscous
        friction ``D`` (n,) as inputs (symbolic or numbers alike)."""
        key = ("sx", self.tree.structure())
        if key not in _PARAMETRIC_PROJECTIONS:
            n = self.n
            f, fd, fdd = (ca.SX.sym(name, n) for name in ("f", "fd", "fdd"))
            theta = ca.SX.sym("theta", self.tree.LINK_PARAMETERS * n)
            D = ca.SX.sym("damping", n)
            tree = self.tree.parametric(theta)
            zero = ca.SX.zeros(n)
            a4 = tree.rnea(f, zero, zero)
            a1 = tree.rnea(f, zero, fd, gravity=False)
            a2 = tree.rnea(f, fd, fdd, gravity=False)
            name = f"{_c_name(self.name)}_projection_parametric"
            _PARAMETRIC_PROJECTIONS[key] = dense_function(
                name, [f, fd, fdd, theta, D], list(ca.cse([a1, a2, D * fd, a4])),
                ["f", "df_ds", "d2f_ds2", "theta", "damping"], ["a1", "a2", "a3", "a4"])
        return _PARAMETRIC_PROJECTIONS[key]

    def parametric_projection(self, compiled: bool = True, cache_dir=None) -> BatchFunction:
        """:meth:`parametric_projection_function` as a numeric evaluator - one compiled
        function for every robot of this kinematic tree (payloads, inertia errors,
        friction: a new variant compiles nothing)."""
        key = (self.tree.structure(), compiled, None if cache_dir is None else str(cache_dir))
        if key not in _PARAMETRIC_PROJECTIONS:
            fn = self.parametric_projection_function()
            if compiled:
                fn = compile_functions([fn], f"projection_parametric_{_c_name(self.name)}",
                                       directory=cache_dir)[0]
            _PARAMETRIC_PROJECTIONS[key] = BatchFunction(fn)
        return _PARAMETRIC_PROJECTIONS[key]

    @cached_property
    def _batch(self) -> dict[str, BatchFunction]:
        """Numeric evaluators: the functions compiled into one cached C library."""
        tag = _c_name(self.name)
        compiled = compile_recipe(lambda: [self.functions[k] for k in ROBOT_FUNCTIONS],
                                  [f"{tag}_{k}" for k in ROBOT_FUNCTIONS], f"robot_{tag}",
                                  self._recipe())
        return dict(zip(ROBOT_FUNCTIONS, (BatchFunction(f) for f in compiled)))

    def _recipe(self) -> str:
        """Everything the robot's generated functions are made from: its name, its tree
        (structure and inertial parameters), friction, and the source of the modules that
        build them (for :func:`~timescale.codegen.compile.compile_recipe`: a library on disk loads
        without building its graphs)."""
        return " ".join([self.name, repr(self.tree.structure()),
                         self.tree.inertial_parameters().tobytes().hex(),
                         self.damping.tobytes().hex(),
                         source_hash(sys.modules[__name__], rigid_body, spatial, batch)])

    def inverse_dynamics(self, q: ArrayOrSymbol, v: ArrayOrSymbol, a: ArrayOrSymbol):
        """Rigid-body inverse dynamics ``M(q) a + c(q, v) + g(q)`` (n,), friction excluded."""
        return self._batch["inverse_dynamics"](q, v, a)

    def mass_matrix(self, q: ArrayOrSymbol):
        """Joint-space inertia ``M(q)`` (n, n), armature included."""
        return self._batch["mass_matrix"](q)

    def bias(self, q: ArrayOrSymbol, v: ArrayOrSymbol):
        """Coriolis/centrifugal plus gravity ``c(q, v) + g(q)`` (n,), friction excluded."""
        return self._batch["bias"](q, v)

    def gravity(self, q: ArrayOrSymbol):
        """Gravity torque ``g(q)`` (n,)."""
        return self._batch["gravity"](q)

    def friction(self, q: ArrayOrSymbol, v: ArrayOrSymbol):
        """Viscous friction torque ``D v`` (n,), ``D = diag(damping)``."""
        return self._batch["friction"](q, v)

    def forward_dynamics(self, q: ArrayOrSymbol, v: ArrayOrSymbol, tau: ArrayOrSymbol):
        """Joint acceleration ``M^-1 (tau - c - g - D v)`` (n,), articulated body algorithm."""
        return self._batch["forward_dynamics"](q, v, tau)

    # -- variations ----------------------------------------------------------------
    def _derived(self, model: pin.Model | None = None, **changes: Any) -> Robot:
        kwargs = dict(
            name=self.name, model=self._model if model is None else model, limits=self.limits,
            damping=self.damping, description=self.description, source=self.source,
            units=self.units,
        )
        kwargs.update(changes)
        return Robot(**kwargs)

    def with_scaled_inertia(
        self, factor: float | Sequence[float] | Mapping[str, float], name: str | None = None
    ) -> Robot:
        """Scale link masses and rotational inertias (the centres of mass stay).

        Args:
            factor: one factor for every link, a sequence of n factors (link i is
                the one joint i moves), or a mapping joint name -> factor.
            name: name of the new robot (default ``"<name>*inertia"``).
        """
        factors = self._per_joint(factor, "inertia factor")
        if np.any(factors <= 0):
            raise RobotModelError(f"inertia factors must be > 0, got {factors.tolist()}")
        model = pin.Model(self._model)
        for i in range(self.n):
            inertia = model.inertias[i + 1]
            model.inertias[i + 1] = pin.Inertia(
                inertia.mass * factors[i], inertia.lever, inertia.inertia * factors[i])
        return self._derived(model, name=name or f"{self.name}*inertia")

    def with_payload(
        self,
        mass: float,
        com: Sequence[float] = (0.0, 0.0, 0.0),
        inertia: np.ndarray | None = None,
        name: str | None = None,
    ) -> Robot:
        """Add a rigid payload to the last link.

        Args:
            mass: payload mass (kg), > 0.
            com: its centre of mass in the last joint's frame (m).
            inertia: its rotational inertia about its com (3x3, kg m^2); default a point mass.
        """
        if not np.isfinite(mass) or mass <= 0:
            raise RobotModelError(f"payload mass must be a positive number, got {mass!r}")
        com = np.asarray(com, dtype=float).reshape(-1)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise RobotModelError(f"payload com must be 3 finite numbers, got {com.tolist()}")
        inertia = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=float)
        model = pin.Model(self._model)
        last = model.njoints - 1
        model.inertias[last] = model.inertias[last] + pin.Inertia(mass, com, inertia)
        return self._derived(model, name=name or f"{self.name}+payload")

    def with_gravity(self, gravity: Sequence[float], name: str | None = None) -> Robot:
        """Replace the gravity acceleration (3,), m/s^2 in the base frame (zeros: none)."""
        g = np.asarray(gravity, dtype=float).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise RobotModelError(f"gravity must be 3 finite numbers, got {g.tolist()}")
        model = pin.Model(self._model)
        model.gravity = pin.Motion(g, np.zeros(3))
        return self._derived(model, name=name or f"{self.name}@gravity")

    def with_friction(self, damping: float | Sequence[float] | Mapping[str, float]) -> Robot:
        """Replace the viscous friction coefficients (N m s/rad or N s/m), one per joint."""
        return self._derived(damping=self._per_joint(damping, "damping"))

    def with_torque_limits(self, torque: float | Sequence[float] | Mapping[str, float]) -> Robot:
        """Replace the torque limits ``tau_max`` (N m or N), one per joint."""
        limits = JointLimits(self.limits.lower, self.limits.upper, self.limits.velocity,
                             self._per_joint(torque, "torque limit", base=self.limits.torque))
        return self._derived(limits=limits)

    def with_velocity_limits(
        self, velocity: float | Sequence[float] | Mapping[str, float]
    ) -> Robot:
        """Replace the joint velocity limits (rad/s or m/s), ``inf`` for none."""
        limits = JointLimits(self.limits.lower, self.limits.upper,
                             self._per_joint(velocity, "velocity limit", base=self.limits.velocity),
                             self.limits.torque)
        return self._derived(limits=limits)

    def _per_joint(self, value: Any, what: str, base: np.ndarray | None = None) -> np.ndarray:
        return per_joint(value, self.joint_names, what, self.name, base)

    # -- checks ----------------------------------------------------------------
    def _check_inertias(self) -> None:
        for j in self.tree.joints:
            if not np.isfinite(j.mass) or j.mass < 0:
                raise RobotModelError(
                    f"robot {self.name!r}: link of joint {j.name!r} has mass {j.mass}, "
                    "expected a mass >= 0")
            eig = np.linalg.eigvalsh(0.5 * (j.inertia + j.inertia.T))
            if np.any(eig < -1e-12):
                raise RobotModelError(
                    f"robot {self.name!r}: link of joint {j.name!r} has an inertia with "
                    f"negative eigenvalue {eig.min():.3g}, expected positive semi-definite")
        rng = np.random.default_rng(0)
        lo = np.where(np.isfinite(self.limits.lower), self.limits.lower, -np.pi)
        hi = np.where(np.isfinite(self.limits.upper), self.limits.upper, np.pi)
        model, data = self._model, self._model.createData()
        M = pin.crba(model, data, self.to_pinocchio_configuration(rng.uniform(lo, hi)))
        M = np.triu(M) + np.triu(M, 1).T
        eig, vec = np.linalg.eigh(M)
        if eig[0] < MIN_MASS_MATRIX_EIGENVALUE:
            worst = self.joint_names[int(np.argmax(np.abs(vec[:, 0])))]
            raise RobotModelError(
                f"robot {self.name!r}: the mass matrix is singular (eigenvalue {eig[0]:.3g}); "
                f"joint {worst!r} moves no mass. Expected every joint to carry a link with mass")


def per_joint(
    value: Any, names: Sequence[str], what: str, robot: str, base: np.ndarray | None = None
) -> np.ndarray:
    """One float per joint from a scalar, a sequence of n values, or a mapping joint -> value.

    With a mapping, joints it does not name keep their value in ``base`` (default 1).
    """
    n = len(names)
    if isinstance(value, Mapping):
        out = (np.ones(n) if base is None else np.asarray(base, dtype=float)).copy()
        for key, val in value.items():
            if key not in names:
                raise RobotModelError(
                    f"{what}: unknown joint {key!r} of robot {robot!r} "
                    f"(joints: {', '.join(names)})")
            out[list(names).index(key)] = float(val)
        return out
    return _vector(value, n, what, robot)


def _vector(value: Any, n: int, what: str, robot: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise RobotModelError(
            f"robot {robot!r}: {what} has shape {arr.shape}, expected one value or {n} values")
    if np.any(np.isnan(arr)):
        raise RobotModelError(f"robot {robot!r}: {what} contains NaN: {arr.tolist()}")
    return arr


def _checked_limits(limits: JointLimits, n: int, robot: str, names: Sequence[str]) -> JointLimits:
    lower = _vector(limits.lower, n, "lower position limit", robot)
    upper = _vector(limits.upper, n, "upper position limit", robot)
    velocity = _vector(limits.velocity, n, "velocity limit", robot)
    torque = _vector(limits.torque, n, "torque limit", robot)
    for i, name in enumerate(names):
        if not torque[i] > 0 or not np.isfinite(torque[i]):
            raise RobotModelError(
                f"robot {robot!r}: joint {name!r} has torque limit {torque[i]:g}; expected a "
                "finite limit > 0 (pass torque_limits=... to load_robot to set one)")
        if not velocity[i] > 0:
            raise RobotModelError(
                f"robot {robot!r}: joint {name!r} has velocity limit {velocity[i]:g}; "
                "expected > 0 (inf for none)")
        if not lower[i] < upper[i]:
            raise RobotModelError(
                f"robot {robot!r}: joint {name!r} has position limits "
                f"[{lower[i]:g}, {upper[i]:g}]; expected lower < upper")
    return JointLimits(lower, upper, velocity, torque)


