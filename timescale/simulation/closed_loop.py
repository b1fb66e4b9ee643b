"""The closed loop: primary controller + on-line bounds + secondary loop + true plant.

One CasADi function is one step of the whole loop; it is generated as C and
rolled out over the horizon in one call (:meth:`timescale.compile.NativeBatch.scan`),
so a run costs no Python per step.  :func:`reference_run` is the same loop in
plain Python (numpy and the robots' own functions, the secondary loop eq. by
eq.), which the tests hold the generated C to.

Two modes:

* ``continuous`` - the loop's states ``s, s', x_f`` are integrated together with
  the plant, fixed-step RK4 of step ``dt``, the controller evaluated at every stage;
* ``sampled`` - the paper's experiment: every ``dt`` (= ``h``) the controller
  reads the measurement (optionally one sample old, optionally noisy), the
  secondary loop steps (``s += h s' + h^2 s''/2``, ``s' += h s''``,
  ``x_f += h x_f'``) and the torque is held while the plant is integrated with
  ``substeps`` RK4 steps.

In both, the commanded torque saturates at the true actuator limits (the
plant's), a torque disturbance may be added, ``s'`` is kept >= 0 and ``s`` in
``[s0, sf]``: ``s`` never decreases.  In ``nominal`` execution the reference
follows the nominal profile unsaturated: ``s'' = s''_n(s) + (alpha/2)(s'_n(s)^2 - s'^2)``
(eq. 21 with ``beta = 1``), whose solution is the profile's own time law ``s_n(t)``
(the term in ``alpha`` only removes the integrator's drift from it).

State: ``q (n), q' (n), s, s', x_f, t`` [, delayed measurement ``q_m, q'_m``].
Per-step input: measurement noise on ``q, q'`` (2n) and a torque disturbance (n).
Recorded per step: commanded and applied torque, ``s''``, ``s''_min``, ``s''_max``,
``gamma``, ``u_s``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ..codegen.compile import (
    Evaluator,
    c_identifier,
    compile_functions,
    compile_recipe,
    source_hash,
)
from ..errors import TimescaleError
from ..online.controllers import Gains, ModelFunctions, controller_terms
from ..online.reference_profile import ReferenceProfile
from ..online.scaling import SecondaryLoop, bounds_reference, bounds_sx
from ..path.paths import JointPath
from ..robot.model import Robot
from ..tolerances import (
    END_SNAP_Q,
    END_SNAP_STEPS,
    PATH_LIMIT_CHECK_POINTS,
    PROFILE_MIN_CAPACITY,
    ZERO_INERTIA_RELATIVE,
)
from .loop_data import ProfileData, SplineData, capacity, spline_of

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
        """The loop of a :class:`~timescale.planning.Plan`: its model, path, profile and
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
    (:meth:`~timescale.rigid_body.KinematicTree.inertial_parameters`), its viscous
    friction (n,) and its torque limits (n,)."""
    return np.concatenate([plant.tree.inertial_parameters(), plant.damping,
                           plant.torque_limits])


def _unpack(cfg: LoopConfig, p: ca.SX):
    """SX views of :func:`loop_parameters`: path evaluator, profile evaluator, kp, kv, eps,
    end snap (coefficient of h^2, distance), plant (or None), the loop's constants and the
    model (or None)."""
    n = cfg.n
    path_cap, prof_cap = _layout(cfg)
    at = 0
    if path_cap is None:
        def path_at(s):
            return cfg.path.symbolic(s)
    else:
        size = SplineData.size(path_cap, n)
        path_data, at = p[:size], size

        def path_at(s):
            return SplineData.sx(s, path_data, path_cap, n)
    size = ProfileData.size(prof_cap)
    prof_data = p[at:at + size]
    at += size
    kp, kv, eps = (p[at + j * n:at + (j + 1) * n] for j in range(3))
    constants = tuple(p[at + 3 * n + j] for j in range(4))
    snap = (p[at + 3 * n + 4], p[at + 3 * n + 5])  # (coefficient of h^2, distance)
    at += 3 * n + 6
    plant = None
    if cfg.parametric_plant:
        m = cfg.plant.tree.LINK_PARAMETERS * n
        plant = (p[at:at + m], p[at + m:at + m + n], p[at + m + n:at + m + 2 * n])
        at += m + 2 * n
    model = None
    if cfg.model_parameters is not None:
        m = cfg.model.tree.LINK_PARAMETERS * n
        model = (p[at:at + m], p[at + m:at + m + n])

    def nominal(s):
        return ProfileData.sx(s, prof_data, prof_cap)
    return path_at, nominal, kp, kv, eps, snap, plant, constants, model


def controller_model(cfg: LoopConfig, parameters=None):
    """What :func:`~timescale.controllers.controller_terms` reads the model from: the
    robot, or :meth:`~timescale.controllers.ModelFunctions.parametric` at ``parameters``
    ((theta, D): SX views of the step's data, or ``cfg.model_parameters``'s numbers by
    default)."""
    if cfg.model_parameters is None:
        return cfg.model
    if parameters is None:
        m = cfg.model.tree.LINK_PARAMETERS * cfg.n
        mp = np.asarray(cfg.model_parameters, float)
        parameters = (ca.DM(mp[:m]), ca.DM(mp[m:]))
    return ModelFunctions.parametric(cfg.model, *parameters)


# -- the symbolic step ----------------------------------------------------------------
def _law_terms(cfg: LoopConfig, ctrl, nominal, eps, qm, vm, s, sd, xf, constants=None):
    """Controller, bounds and secondary loop at one instant (SX); ``constants``: the
    loop's ``alpha, beta, k, a`` (SX data; default its numbers)."""
    s0, sf = cfg.path.s0, cfg.path.sf
    tmax = ca.DM(cfg.scaler_limits)
    # at the end the reference holds s = sf, s' = 0, s'' = 0 (an RK4 stage may look past it)
    done = s >= sf
    sd = ca.if_else(done, 0, sd)
    sc = ca.fmin(ca.fmax(s, s0), sf)
    b1, b2 = ctrl(sc, sd, qm, vm)
    smin, smax = bounds_sx(b1, b2, -tmax, tmax, eps)
    sdn, sddn = nominal(sc)
    sdd, xf_dot, gamma, us = cfg.loop.sx(sd, xf, sdn, sddn, smin, smax, constants)
    # s never decreases: at rest (s' = 0) the reference cannot brake, so the
    # command must not carry a deceleration the reference will not make
    sdd = ca.if_else(sd <= 0, ca.fmax(sdd, 0), sdd)
    sdd = ca.if_else(done, 0, sdd)
    xf_dot = ca.if_else(done, 0, xf_dot)
    tau_cmd = b1 * sdd + b2
    return sdd, xf_dot, tau_cmd, ca.vertcat(smin, smax, gamma, us)


def _sample_update(s, sd, xf, sdd, xf_dot, h):
    """The sampled secondary loop's update over one period ``h`` (SX)."""
    return s + h * sd + 0.5 * h**2 * sdd, sd + h * sdd, xf + h * xf_dot


def _settled(s, s1, sd1, sf, snap):
    """``s1, s'1`` after a step from ``s``: ``s`` never decreases nor passes ``sf``; a
    reference come to rest within ``snap`` of ``sf`` is put on it, and from ``sf`` on it
    rests (SX)."""
    s1 = ca.fmin(ca.fmax(s1, s), sf)
    s1 = ca.if_else((sd1 <= 0) * (s1 >= sf - snap), sf, s1)
    return s1, ca.if_else(s1 >= sf, 0, ca.fmax(sd1, 0))


def build_step(cfg: LoopConfig) -> ca.Function:
    """The closed-loop step ``(z, w, p) -> (z_next, y)`` as a CasADi function (module doc);
    ``p`` is :func:`loop_parameters` (the path, the profile, the gains as data)."""
    n = cfg.n
    p = ca.SX.sym("p", loop_parameters(cfg).size)
    path_at, nominal, kp, kv, eps, snap, plant, constants, model = _unpack(cfg, p)
    ctrl_model = controller_model(cfg, model)

    def ctrl(s, sd, q, v):
        f, fd, fdd = path_at(s)
        return controller_terms(cfg.controller, ctrl_model, kp, kv, f, fd, fdd, sd, q, v)

    if plant is None:
        fd_plant = cfg.plant.functions["forward_dynamics"]
        tlim = ca.DM(cfg.plant.torque_limits)
    else:  # the plant as data: its tree's algorithms over symbolic inertial parameters
        theta, damping, tlim = plant
        tree = cfg.plant.tree.parametric(theta)

        def fd_plant(q_, v_, tau_):
            return tree.aba(q_, v_, tau_ - damping * v_)
    fd_after = None if cfg.plant_switch is None else \
        cfg.plant_switch[1].functions["forward_dynamics"]

    def fd(q_, v_, tau_, s_):
        if fd_after is None:
            return fd_plant(q_, v_, tau_)
        return ca.if_else(s_ >= cfg.plant_switch[0], fd_after(q_, v_, tau_),
                          fd_plant(q_, v_, tau_))

    z = ca.SX.sym("z", cfg.n_state)
    w = ca.SX.sym("w", 3 * n)
    noise_q, noise_v, dist = w[:n], w[n:2 * n], w[2 * n:]
    q, v = z[:n], z[n:2 * n]
    s, sd, xf, t = z[2 * n], z[2 * n + 1], z[2 * n + 2], z[2 * n + 3]
    h = cfg.dt
    sf = cfg.path.sf

    def applied(tau_cmd):
        return ca.fmin(ca.fmax(tau_cmd, -tlim), tlim) + dist

    if cfg.mode == "continuous":
        def rhs(zq, zv, zs, zsd, zxf, zt):
            sdd, xf_dot, tau_cmd, extra = _law_terms(cfg, ctrl, nominal, eps, zq, zv, zs, zsd,
                                                     zxf, constants)
            tau = applied(tau_cmd)
            return (zv, fd(zq, zv, tau, zs), zsd, sdd, xf_dot, tau_cmd, tau, sdd, extra)

        k1 = rhs(q, v, s, sd, xf, t)
        y = ca.vertcat(k1[5], k1[6], k1[7], k1[8])
        k2 = rhs(*(a + 0.5 * h * b for a, b in zip((q, v, s, sd, xf), k1[:5])), t + 0.5 * h)
        k3 = rhs(*(a + 0.5 * h * b for a, b in zip((q, v, s, sd, xf), k2[:5])), t + 0.5 * h)
        k4 = rhs(*(a + h * b for a, b in zip((q, v, s, sd, xf), k3[:5])), t + h)
        nxt = [a + h / 6 * (b1_ + 2 * b2_ + 2 * b3_ + b4_) for a, b1_, b2_, b3_, b4_ in
               zip((q, v, s, sd, xf), k1[:5], k2[:5], k3[:5], k4[:5])]
        q1, v1, s1, sd1, xf1 = nxt
        extra_state = []
    else:
        if cfg.delay:
            qm, vm = z[4 + 2 * n:4 + 3 * n], z[4 + 3 * n:4 + 4 * n]
        else:
            qm, vm = q + noise_q, v + noise_v
        sdd, xf_dot, tau_cmd, extra = _law_terms(cfg, ctrl, nominal, eps, qm, vm, s, sd, xf,
                                                 constants)
        tau = applied(tau_cmd)
        y = ca.vertcat(tau_cmd, tau, sdd, extra)
        dt = h / cfg.substeps
        q1, v1 = q, v
        for _ in range(cfg.substeps):  # torque held over the sample
            a1 = fd(q1, v1, tau, s)
            a2 = fd(q1 + 0.5 * dt * v1, v1 + 0.5 * dt * a1, tau, s)
            a3 = fd(q1 + 0.5 * dt * (v1 + 0.5 * dt * a1), v1 + 0.5 * dt * a2, tau, s)
            a4 = fd(q1 + dt * (v1 + 0.5 * dt * a2), v1 + dt * a3, tau, s)
            q1, v1 = (q1 + dt * v1 + dt**2 / 6 * (a1 + a2 + a3),
                      v1 + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4))
        s1, sd1, xf1 = _sample_update(s, sd, xf, sdd, xf_dot, h)
        extra_state = [q + noise_q, v + noise_v] if cfg.delay else []
    t1 = t + h
    s1, sd1 = _settled(s, s1, sd1, sf, ca.fmax(snap[0] * h**2, snap[1]))
    z1 = ca.vertcat(q1, v1, s1, sd1, xf1, t1, *extra_state)
    z1, y = ca.cse([z1, y])  # controller and plant share the transforms of q
    return ca.Function("closed_loop", [z, w, p], [z1, y], ["z", "w", "p"], ["z_next", "y"])


#: compiled steps by the structure they were built from (robots by identity), and by
#: the content of their generated code (the disk cache's key)
_COMPILED: dict[tuple, object] = {}
_BY_CONTENT: dict[int, object] = {}


def _structure(cfg: LoopConfig) -> tuple:
    """What the generated step depends on: everything but the path's and the profile's
    numbers, the gains, the loop's constants and the tolerances (which are data)."""
    path = cfg.path
    path_cap, prof_cap = _layout(cfg)
    path_key = (id(path),) if path_cap is None else ("spline", path_cap, path.s0, path.sf)
    switch = None if cfg.plant_switch is None else (cfg.plant_switch[0],
                                                     id(cfg.plant_switch[1]))
    plant = (("parametric", cfg.plant.tree.structure()) if cfg.parametric_plant
             else id(cfg.plant))
    model = (id(cfg.model) if cfg.model_parameters is None
             else ("parametric", cfg.model.tree.structure()))
    return (model, plant, switch, cfg.controller, cfg.loop.kind, cfg.loop.conflict,
            cfg.mode, cfg.dt,
            cfg.substeps, cfg.delay, tuple(cfg.scaler_limits), path_key, prof_cap,
            cfg.n_state)


def _recipe(cfg: LoopConfig) -> str | None:
    """What the generated step is made from, as content (for
    :func:`~timescale.compile.compile_recipe`: a library on disk then loads without
    building the step's graph, ~0.4 s for a 6-joint arm): :func:`_structure` with the
    robots by their content (name, tree, inertias, friction, limits) instead of their
    identity, and the source of every module that builds it.  None for an analytic path,
    which enters the step as its own graph (its content is that graph)."""
    if _layout(cfg)[0] is None:
        return None

    def robot(r: Robot, parametric: bool):
        lim = r.limits
        return (("parametric", r.name, r.tree.structure()) if parametric else
                (r._recipe(), *(np.asarray(a, float).tobytes().hex() for a in (
                    lim.lower, lim.upper, lim.velocity, lim.torque))))

    key = list(_structure(cfg))
    key[0] = robot(cfg.model, cfg.model_parameters is not None)
    key[1] = robot(cfg.plant, cfg.parametric_plant)
    if cfg.plant_switch is not None:
        key[2] = (cfg.plant_switch[0], robot(cfg.plant_switch[1], False))
    from .. import tolerances as tol
    from ..online import controllers
    from ..online import scaling as online
    from ..path import spline
    from ..planning import profile
    from ..robot import model as robot_module
    from ..robot import rigid_body, spatial
    from . import loop_data
    return repr(key) + source_hash(sys.modules[__name__], controllers, loop_data, online,
                                   profile, rigid_body, spatial, spline, robot_module, tol)


def compiled_step(cfg: LoopConfig):
    """The step compiled to C (cached on disk by content, :func:`_recipe`), with its scan
    driver.

    A new plan of the same robots, controller, loop and mode reuses it: the path and
    the profile are its data (:func:`loop_parameters`)."""
    key = _structure(cfg)
    if key not in _COMPILED:
        recipe = _recipe(cfg)
        name = f"loop_{c_identifier(cfg.model.name)}"
        if recipe is not None:
            content = hash(recipe)
            if content not in _BY_CONTENT:
                _BY_CONTENT[content] = Evaluator(compile_recipe(
                    lambda: [build_step(cfg)], ["closed_loop"], name, recipe)[0])
        else:
            fn = build_step(cfg)
            content = hash(fn.serialize())
            if content not in _BY_CONTENT:
                _BY_CONTENT[content] = Evaluator(compile_functions([fn], name)[0])
        _COMPILED[key] = (_BY_CONTENT[content], (cfg.model, cfg.plant, cfg.path,
                                                 cfg.plant_switch))
    return _COMPILED[key][0]


@dataclass
class RunRecord:
    """Raw traces of a run: ``t`` (N+1,), ``z`` (N+1, n_state), ``y`` (N, n_out).

    ``tau_cmd``, ``tau`` (commanded, applied) and the ``s''`` columns are the values at
    the start of each step, at state ``k``: in ``continuous`` mode the controller runs
    at every RK4 stage, so the plant integrates a torque that changes within the step
    (replaying ``tau`` held over the step does not reproduce the motion where the torque
    switches); in ``sampled`` mode they are held over the sample.

    ``sddot_min, sddot_max`` are -inf / +inf where no joint bounds ``s''`` (every
    ``|b1_i|`` under its zero-inertia tolerance: where ``f'(s) = 0``, at a clamped
    spline's ends, and after arrival, where the reference rests)."""

    t: np.ndarray
    z: np.ndarray
    y: np.ndarray
    n: int
    info: dict = field(default_factory=dict)

    # columns: (array, offset in units of n, offset, width in units of n, width)
    q = property(lambda self: self._cols("z", 0, 0, 1, 0))
    qd = property(lambda self: self._cols("z", 1, 0, 1, 0))
    s = property(lambda self: self._cols("z", 2, 0, 0, 1))
    sdot = property(lambda self: self._cols("z", 2, 1, 0, 1))
    xf = property(lambda self: self._cols("z", 2, 2, 0, 1))
    tau_cmd = property(lambda self: self._cols("y", 0, 0, 1, 0))
    tau = property(lambda self: self._cols("y", 1, 0, 1, 0))
    sddot = property(lambda self: self._cols("y", 2, 0, 0, 1))
    sddot_min = property(lambda self: self._cols("y", 2, 1, 0, 1))
    sddot_max = property(lambda self: self._cols("y", 2, 2, 0, 1))
    gamma = property(lambda self: self._cols("y", 2, 3, 0, 1))
    u_s = property(lambda self: self._cols("y", 2, 4, 0, 1))

    def _cols(self, which: str, a_n: int, a: int, w_n: int, w: int) -> np.ndarray:
        start, width = a_n * self.n + a, w_n * self.n + w
        arr = getattr(self, which)
        return arr[:, start] if (w_n, w) == (0, 1) else arr[:, start:start + width]


def _has_inputs(cfg: LoopConfig) -> bool:
    """Whether :func:`disturbance_inputs` can be anything but zeros."""
    noisy = cfg.mode == "sampled" and (cfg.noise[0] > 0 or cfg.noise[1] > 0)
    return noisy or cfg.disturbance is not None


def disturbance_inputs(cfg: LoopConfig, steps: int, seed: int = 0) -> np.ndarray:
    """Per-step inputs ``w`` (steps, 3n): noise on ``q, q'`` and the torque disturbance."""
    n = cfg.n
    rng = np.random.default_rng(seed)
    w = np.zeros((steps, 3 * n))
    if cfg.mode == "sampled" and (cfg.noise[0] > 0 or cfg.noise[1] > 0):
        w[:, :n] = rng.normal(0.0, cfg.noise[0], (steps, n))
        w[:, n:2 * n] = rng.normal(0.0, cfg.noise[1], (steps, n))
    if cfg.disturbance is not None:
        start = int(np.ceil(cfg.disturbance_from / cfg.dt - 1e-9))
        w[start:, 2 * n:] = np.asarray(cfg.disturbance, float)
    return w


def rollout(cfg: LoopConfig, steps: int, z0: np.ndarray | None = None,
            w: np.ndarray | None = None, step=None) -> RunRecord:
    """Run ``steps`` steps of the generated-C closed loop in one call.

    ``step``: the compiled step (from :func:`compiled_step`), to reuse it across calls.
    """
    step = compiled_step(cfg) if step is None else step
    z0 = initial_state(cfg) if z0 is None else np.asarray(z0, float)
    p = loop_parameters(cfg)
    if w is None and not _has_inputs(cfg):
        w_in = np.zeros(3 * cfg.n)  # the same input at every step: passed once
    else:
        w_in = disturbance_inputs(cfg, steps) if w is None else np.ascontiguousarray(w, float)
    z, y = step.scan(z0, [w_in, p], steps, with_initial=True)
    return RunRecord(z[:, 2 * cfg.n + 3], z, y, cfg.n)


# -- the plain-Python reference -----------------------------------------------------
def reference_run(cfg: LoopConfig, steps: int, z0: np.ndarray | None = None,
                  w: np.ndarray | None = None) -> RunRecord:
    """The same closed loop in plain Python: the secondary loop and the bounds eq. by eq.
    (:mod:`timescale.online`), the controller and the plant through CasADi's VM."""
    n, h = cfg.n, cfg.dt
    sym = {k: ca.SX.sym(k, n) for k in ("f", "fd", "fdd", "q", "v")}
    sd_sym = ca.SX.sym("sd")
    b1s, b2s = controller_terms(cfg.controller, controller_model(cfg), ca.DM(cfg.gains.kp),
                                ca.DM(cfg.gains.kv), sym["f"], sym["fd"], sym["fdd"], sd_sym,
                                sym["q"], sym["v"])
    ctrl_fn = ca.Function("controller_ref", [sym["f"], sym["fd"], sym["fdd"], sd_sym, sym["q"],
                                             sym["v"]], [b1s, b2s])

    def ctrl(s, sd, q, v):  # the path evaluates itself (numpy), not the step's lookup
        f, fd_, fdd = (np.asarray(x, float).reshape(-1) for x in cfg.path(np.float64(s)))
        return ctrl_fn(f, fd_, fdd, sd, q, v)
    fd_fn = cfg.plant.functions["forward_dynamics"]
    prof = cfg.profile
    tmax = cfg.scaler_limits
    tlim = cfg.plant.torque_limits
    eps = cfg.eps
    snap = cfg.end_snap  # (a profile evaluation: once, not per step)
    s0, sf = cfg.path.s0, cfg.path.sf
    z = initial_state(cfg) if z0 is None else np.asarray(z0, float).copy()
    w = disturbance_inputs(cfg, steps) if w is None else np.asarray(w, float)

    fd_after = None if cfg.plant_switch is None else \
        cfg.plant_switch[1].functions["forward_dynamics"]

    def fd(q, v, tau, s):  # the plant, or the one after the switch
        use = fd_after if fd_after is not None and s >= cfg.plant_switch[0] else fd_fn
        return np.array(use(q, v, tau)).reshape(-1)

    def law(qm, vm, s, sd, xf, t):
        sc = min(max(s, s0), sf)
        sd = 0.0 if s >= sf else sd
        b1, b2 = (np.array(x).reshape(-1) for x in ctrl(sc, sd, qm, vm))
        smin, smax = bounds_reference(b1, b2, -tmax, tmax, eps)
        sdn, sddn = (float(x) for x in prof.at(sc))
        sdd, xf_dot, gamma, us = cfg.loop.reference(sd, xf, sdn, sddn, smin, smax)
        if sd <= 0:  # at rest the reference cannot brake (s never decreases)
            sdd = max(sdd, 0.0)
        if s >= sf:  # arrived: s = sf, s' = 0, s'' = 0
            sdd, xf_dot = 0.0, 0.0
        return sdd, xf_dot, b1 * sdd + b2, [smin, smax, gamma, us]

    zs, ys = [z.copy()], []
    for k in range(steps):
        q, v = z[:n], z[n:2 * n]
        s, sd, xf, t = z[2 * n:2 * n + 4]
        dist = w[k, 2 * n:]
        if cfg.mode == "continuous":
            def rhs(state, tt, dist=dist):
                qq, vv, ss, ssd, xxf = state
                sdd, xf_dot, tau_cmd, extra = law(qq, vv, ss, ssd, xxf, tt)
                tau = np.clip(tau_cmd, -tlim, tlim) + dist
                return [vv, fd(qq, vv, tau, ss), ssd, sdd, xf_dot], (tau_cmd, tau, sdd, extra)

            x0 = [q, v, s, sd, xf]
            d1, out = rhs(x0, t)
            d2, _ = rhs([a + 0.5 * h * b for a, b in zip(x0, d1)], t + 0.5 * h)
            d3, _ = rhs([a + 0.5 * h * b for a, b in zip(x0, d2)], t + 0.5 * h)
            d4, _ = rhs([a + h * b for a, b in zip(x0, d3)], t + h)
            q1, v1, s1, sd1, xf1 = (a + h / 6 * (b1_ + 2 * b2_ + 2 * b3_ + b4_)
                                    for a, b1_, b2_, b3_, b4_ in zip(x0, d1, d2, d3, d4))
            tau_cmd, tau, sdd, extra = out
            extra_state = []
        else:
            if cfg.delay:
                qm, vm = z[4 + 2 * n:4 + 3 * n], z[4 + 3 * n:4 + 4 * n]
            else:
                qm, vm = q + w[k, :n], v + w[k, n:2 * n]
            sdd, xf_dot, tau_cmd, extra = law(qm, vm, s, sd, xf, t)
            tau = np.clip(tau_cmd, -tlim, tlim) + dist
            dt = h / cfg.substeps
            q1, v1 = q, v
            for _ in range(cfg.substeps):
                a1 = fd(q1, v1, tau, s)
                a2 = fd(q1 + 0.5 * dt * v1, v1 + 0.5 * dt * a1, tau, s)
                a3 = fd(q1 + 0.5 * dt * (v1 + 0.5 * dt * a1), v1 + 0.5 * dt * a2, tau, s)
                a4 = fd(q1 + dt * (v1 + 0.5 * dt * a2), v1 + dt * a3, tau, s)
                q1, v1 = (q1 + dt * v1 + dt**2 / 6 * (a1 + a2 + a3),
                          v1 + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4))
            s1 = s + h * sd + 0.5 * h**2 * sdd
            sd1 = sd + h * sdd
            xf1 = xf + h * xf_dot
            extra_state = [q + w[k, :n], v + w[k, n:2 * n]] if cfg.delay else []
        t1 = t + h
        s1 = min(max(s1, s), sf)
        if sd1 <= 0 and s1 >= sf - snap:  # at rest just short of the end
            s1 = sf
        sd1 = 0.0 if s1 >= sf else max(sd1, 0.0)
        z = np.concatenate([q1, v1, [s1, sd1, xf1, t1], *extra_state])
        zs.append(z.copy())
        ys.append(np.concatenate([tau_cmd, tau, [sdd], extra]))
    zs = np.array(zs)
    return RunRecord(zs[:, 2 * n + 3], zs, np.array(ys), n)
