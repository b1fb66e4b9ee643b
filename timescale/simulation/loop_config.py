"""What one closed loop is: :class:`LoopConfig` (model, plant, path, profile, controller,
gains, secondary loop, mode, step, noise, delay, disturbance), its initial state, and the
layout of the numbers the generated step reads as data (:func:`loop_parameters`: the path
and profile tables, gains, the controller's model and the plant as parameters).

:mod:`timescale.simulation.closed_loop` builds and compiles the step from it;
:mod:`timescale.simulation.twin` runs the same loop in plain Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..errors import TimescaleError
from ..online.controllers import Gains
from ..online.reference_profile import ReferenceProfile
from ..online.scaling import SecondaryLoop
from ..path.paths import JointPath
from ..robot.model import Robot
from ..tolerances import (
    END_SNAP_Q,
    END_SNAP_STEPS,
    PATH_LIMIT_CHECK_POINTS,
    PROFILE_MIN_CAPACITY,
    ZERO_INERTIA_RELATIVE,
)
from .loop_data import ProfileData, capacity, spline_of

MODES = ("continuous", "sampled")


@dataclass(frozen=True)
class LoopConfig:
    """Everything one closed-loop run needs.

    Attributes:
        model: the controller's robot model (nominal).
        plant: the true robot (integrated; its torque limits saturate the actuators).
        path: the path ``q = f(s)``.
        profile: the nominal profile (and time law) the loop follows.
        controller: ``"computed-torque"`` or ``"feedforward-pd"``; ``gains`` its gains.
        loop: the secondary loop (nominal execution, Algorithm 1 or 2).
        mode: ``"continuous"`` or ``"sampled"``; ``dt``: RK4 step or sampling period (s);
        substeps: RK4 steps of the plant per sample (sampled mode).
        delay: the controller reads the measurement of the previous sample (sampled).
        noise: standard deviation of measurement noise on ``q`` and ``q'`` (sampled).
        disturbance: constant torque added to the applied torque (n,), from
            ``disturbance_from`` (s) on (a step; default from the start).
        plant_switch: ``(s_switch, robot)``: from the sample (or RK4 stage) at which the
            reference reaches ``s_switch`` on, the plant is ``robot`` (a payload picked
            up mid-path, say); same joints and torque limits.
        parametric_plant: the plant's inertial parameters, friction and torque limits
            enter the generated step as data (:func:`plant_parameters`): one compiled
            library serves every plant of the same kinematic tree.
        model_parameters: the controller's model as data of the generated step: its links'
            inertial parameters and its viscous friction (:func:`model_parameters`); the
            model's tree gives the structure.  Algorithm 3 puts its estimate here.
        profile_capacity: the cells the step's profile table holds (default: the
            profile's own, rounded up to a power of two); a loop that swaps profiles
            (Algorithm 3's re-plans) fixes it so that one compiled step reads them all.
        torque_limits: the bounds the on-line scaler uses (default: the model's).
        zero_inertia_eps: per joint, the ``|b1_i|`` below which ``b1_i = 0`` (default:
            the plan's own, by :meth:`from_plan`; else relative to the model's ``a1``).
    """

    model: Robot
    plant: Robot
    path: JointPath
    profile: ReferenceProfile
    controller: str
    gains: Gains
    loop: SecondaryLoop
    mode: str = "continuous"
    dt: float = 1e-3
    substeps: int = 4
    delay: bool = False
    noise: tuple[float, float] = (0.0, 0.0)
    disturbance: np.ndarray | None = None
    disturbance_from: float = 0.0
    plant_switch: tuple[float, Robot] | None = None
    parametric_plant: bool = False
    model_parameters: np.ndarray | None = None
    profile_capacity: int | None = None
    torque_limits: np.ndarray | None = None
    name: str = "run"
    zero_inertia_eps: np.ndarray | None = None

    @classmethod
    def from_plan(cls, plan: Any, plant: Robot, controller: str, gains: Gains,
                  loop: SecondaryLoop, **options: Any) -> LoopConfig:
        """The loop of a :class:`~timescale.planning.planner.Plan`: its model, path, profile and
        zero-inertia tolerance (the planner's, for the torque rows), nothing derived
        again.  ``options``: the other fields (``mode``, ``dt``, ...)."""
        dyn = plan.constraints.dynamics
        eps = np.asarray(plan.constraints.zero_inertia_eps[:dyn.robot.n], float)
        return cls(dyn.robot, plant, dyn.path, ReferenceProfile.from_trajectory(plan.trajectory),
                   controller, gains, loop, zero_inertia_eps=eps, **options)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise TimescaleError(f"mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise TimescaleError(f"dt {self.dt!r}: expected a step > 0 (s)")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise TimescaleError(f"substeps {self.substeps!r}: expected an integer >= 1")
        for what, value in (("model", self.model), ("plant", self.plant)):
            if not isinstance(value, Robot):
                raise TimescaleError(f"{what} {value!r}: expected a timescale Robot")
        if self.plant_switch is not None and self.parametric_plant:
            raise TimescaleError("plant_switch needs a compiled-in plant: set "
                                 "parametric_plant=False")
        if self.plant_switch is not None:
            s_sw, after = self.plant_switch
            if not (isinstance(after, Robot) and after.n == self.plant.n
                    and np.array_equal(after.torque_limits, self.plant.torque_limits)):
                raise TimescaleError(f"plant_switch robot {after!r}: expected a Robot with the "
                                     "plant's joints and torque limits")
            if not (np.isfinite(s_sw) and self.path.s0 < s_sw < self.path.sf):
                raise TimescaleError(f"plant_switch at s = {s_sw!r}: expected a value inside "
                                     f"({self.path.s0:g}, {self.path.sf:g})")
        if self.model.n != self.plant.n or self.path.dim != self.model.n:
            raise TimescaleError(
                f"model, plant and path must have the same number of joints: the model "
                f"{self.model.name!r} has {self.model.n}, the plant {self.plant.name!r} "
                f"{self.plant.n}, the path {self.path.name!r} {self.path.dim}")
        if self.model_parameters is not None:
            size = (self.model.tree.LINK_PARAMETERS + 1) * self.model.n
            mp = np.asarray(self.model_parameters, float)
            if mp.shape != (size,) or not np.all(np.isfinite(mp)):
                raise TimescaleError(f"model_parameters: expected {size} finite numbers (the "
                                     f"links' inertial parameters and the friction), got "
                                     f"shape {mp.shape}")
        if (self.profile_capacity is not None
                and self.profile_capacity < self.profile.profile.cells):
            raise TimescaleError(f"profile_capacity {self.profile_capacity}: the profile has "
                                 f"{self.profile.profile.cells} cells")
        if self.loop.kind == "nominal" and not self.profile.timed:
            raise TimescaleError("nominal execution needs a profile with a time law")

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def scaler_limits(self) -> np.ndarray:
        return self.model.torque_limits if self.torque_limits is None else self.torque_limits

    @property
    def n_state(self) -> int:
        return 2 * self.n + 4 + (2 * self.n if self.delay and self.mode == "sampled" else 0)

    @property
    def end_snap_coefficient(self) -> float:
        """``END_SNAP_STEPS |s''_n(sf)|``: times ``h^2``, the distance before ``sf`` at which
        a reference come to rest is put on ``sf``
        (:data:`~timescale.tolerances.END_SNAP_STEPS`)."""
        last = abs(float(self.profile.profile.sddot(np.array([self.profile.sf]),
                                                     side="left")[0]))
        return END_SNAP_STEPS * last

    @property
    def end_snap(self) -> float:
        """Distance before ``sf`` at which a reference come to rest is put on ``sf``: the
        larger of ``end_snap_coefficient * dt^2`` and :attr:`end_snap_q`."""
        return max(self.end_snap_coefficient * self.dt**2, self.end_snap_q)

    @cached_property
    def end_snap_q(self) -> float:
        """The largest ``d`` such that ``|f(s) - f(sf)|_inf <= END_SNAP_Q`` for every ``s`` in
        ``[sf - d, sf]`` (:data:`~timescale.tolerances.END_SNAP_Q`; sampled at distances
        from 1e-9 to 1e-2 of the path's length, 1.6 % apart)."""
        path = self.path
        s = path.sf - (path.sf - path.s0) * np.concatenate([[0.0], np.logspace(-9, -2, 1001)])
        gap = np.abs(path(s)[0] - path(path.sf)[0]).max(axis=1)
        over = np.flatnonzero(np.maximum.accumulate(gap) > END_SNAP_Q)
        k = (over[0] - 1) if over.size else s.size - 1
        return float(path.sf - s[max(k, 0)])

    @cached_property
    def eps(self) -> np.ndarray:
        """|b1_i| below this counts as b1_i = 0: the plan's zero-inertia tolerance (see
        :meth:`from_plan`), or, for a hand-made profile, the same rule on the model's
        ``a1`` along the path."""
        if self.zero_inertia_eps is not None:
            return np.asarray(self.zero_inertia_eps, float)
        from ..projection import project

        s = self.path.grid(PATH_LIMIT_CHECK_POINTS)
        a1 = project(self.model, self.path).sample(s).a1
        return ZERO_INERTIA_RELATIVE * np.maximum(np.abs(a1).max(axis=0), 1e-300)


def initial_state(cfg: LoopConfig, q0: np.ndarray | None = None) -> np.ndarray:
    """On the path's start (or at ``q0``), ``s = s0``, the robot moving with the reference
    (``q' = f'(s0) s'``), where ``s'`` is

    * ``s'_n(s0)`` where ``f'(s0) = 0`` (a clamped spline): the speed the limits allow
      there, and the robot is at rest whatever ``s'`` is.  A reference that started
      from ``s' = 0`` instead would lag the profile from the first step (Algorithm 2
      read that lag as a model error: +34 % traversal time on ur5-demo, exact model);
    * ``s'_n(s0)`` for a plan (its start speed: 0 unless asked otherwise);
    * 0 for a hand-made profile (the paper's Figure 2 starts at rest and accelerates
      onto its profile)."""
    f0, fd0 = (np.asarray(v, float).reshape(-1) for v in cfg.path(cfg.path.s0)[:2])
    q = f0 if q0 is None else np.asarray(q0, float)
    scale = np.abs(cfg.path(cfg.path.grid(101))[1]).max()
    still = np.abs(fd0).max() <= 1e-9 * max(scale, 1e-300)
    s = cfg.path.s0
    sd = float(cfg.profile.at(s)[0]) if (still or cfg.profile.timed) else 0.0
    z = np.concatenate([q, fd0 * sd, [s, sd, 0.0, 0.0]])
    if cfg.delay and cfg.mode == "sampled":
        z = np.concatenate([z, q, np.zeros(cfg.n)])
    return z


# -- the plan as data ------------------------------------------------------------------
def _layout(cfg: LoopConfig) -> tuple[int | None, int]:
    """Capacities of the packed path (None: an analytic path, kept symbolic) and profile."""
    spline = spline_of(cfg.path)
    path_cap = None if spline is None else capacity(spline.segments)
    cells = cfg.profile.profile.cells if cfg.profile_capacity is None else cfg.profile_capacity
    return path_cap, capacity(cells, PROFILE_MIN_CAPACITY)


def loop_parameters(cfg: LoopConfig) -> np.ndarray:
    """The step's data input: packed path (splines), packed profile, ``kp``, ``kv``,
    ``eps`` (n each), the secondary loop's ``alpha, beta, k, a``, the end snap's
    coefficient of ``h^2`` and its distance from the path [, the plant
    (:func:`plant_parameters`)] [, the model (``cfg.model_parameters``)]."""
    path_cap, prof_cap = _layout(cfg)
    parts = [] if path_cap is None else [spline_of(cfg.path).pack(path_cap)]
    parts += [ProfileData(cfg.profile.profile).pack(prof_cap), cfg.gains.kp, cfg.gains.kv,
              cfg.eps, cfg.loop.constants, [cfg.end_snap_coefficient, cfg.end_snap_q]]
    if cfg.parametric_plant:
        parts.append(plant_parameters(cfg.plant))
    if cfg.model_parameters is not None:
        parts.append(np.asarray(cfg.model_parameters, float))
    return np.concatenate(parts)


def model_parameters(robot: Robot) -> np.ndarray:
    """A controller's model as data (``LoopConfig.model_parameters``): its links' inertial
    parameters and its viscous friction (n,)."""
    return np.concatenate([robot.tree.inertial_parameters(), robot.damping])


def plant_parameters(plant: Robot) -> np.ndarray:
    """A plant as data: its links' inertial parameters
    (:meth:`~timescale.robot.rigid_body.KinematicTree.inertial_parameters`), its viscous
    friction (n,) and its torque limits (n,)."""
    return np.concatenate([plant.tree.inertial_parameters(), plant.damping,
                           plant.torque_limits])
