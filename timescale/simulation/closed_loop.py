"""The closed loop: primary controller + on-line bounds + secondary loop + true plant.

One CasADi function is one step of the whole loop; it is generated as C and
rolled out over the horizon in one call (:meth:`timescale.codegen.native.NativeBatch.scan`),
so a run costs no Python per step.  :func:`~timescale.simulation.twin.reference_run` is
the same loop in plain Python (numpy and the robots' own functions, the secondary loop
eq. by eq.), which the tests hold the generated C to.

Two modes:

* ``continuous`` - the loop's states ``s, s', x_f`` are integrated together with
  the plant, fixed-step RK4 of step ``dt``, the controller evaluated at every stage;
* ``sampled`` - the paper's experiment: every ``dt`` (= ``h``) the controller
  reads the measurement (optionally one sample old, optionally noisy), the
  secondary loop steps (``s += h s' + h^2 s''/2``, ``s' += h s''``,
  ``x_f += h x_f'``: the sample's ``s''`` held; nominal execution instead integrates
  its law between samples, ``substeps`` RK4 steps, so that it keeps the profile's time
  law) and the torque is held while the plant is integrated with ``substeps`` RK4 steps.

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

import casadi as ca
import numpy as np

from ..codegen.compile import c_identifier, compile_functions, compile_recipe, source_hash
from ..codegen.native import Evaluator
from ..online.controllers import ModelFunctions, controller_terms
from ..online.scaling import bounds_sx
from ..robot.model import Robot
from .loop_config import LoopConfig, _layout, initial_state, loop_parameters
from .loop_data import ProfileData, SplineData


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
    """What :func:`~timescale.online.controllers.controller_terms` reads the model from: the
    robot, or :meth:`~timescale.online.controllers.ModelFunctions.parametric` at ``parameters``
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
    """The sampled secondary loop's update over one period ``h`` (SX): ``s''`` held."""
    return s + h * sd + 0.5 * h**2 * sdd, sd + h * sdd, xf + h * xf_dot


def _nominal_sample(cfg: LoopConfig, nominal, s, sd, h, constants=None):
    """Nominal execution's reference over one sample ``h`` (SX): ``cfg.substeps`` RK4 steps
    of eq. 21's law ``s'' = s''_n(s) + (alpha/2)(s'_n(s)^2 - s'^2)``, the profile read at
    every stage as the continuous loop reads it, so that ``s(t)`` is the profile's time law
    between samples too (holding the sample's ``s''`` drifted ahead of it: paper-experiment
    arrived at 3.009 s against the plan's 3.054 s).  The same rules as :func:`_law_terms`:
    from ``sf`` on it rests, at rest it does not brake.  Returns ``s1, s'1``."""
    s0, sf = cfg.path.s0, cfg.path.sf

    def rhs(s_, sd_):
        done = s_ >= sf
        sd_ = ca.if_else(done, 0, sd_)
        sdn, sddn = nominal(ca.fmin(ca.fmax(s_, s0), sf))
        sdd = cfg.loop.sx(sd_, 0, sdn, sddn, 0, 0, constants)[0]
        sdd = ca.if_else(sd_ <= 0, ca.fmax(sdd, 0), sdd)
        return sd_, ca.if_else(done, 0, sdd)

    dt = h / cfg.substeps
    for _ in range(cfg.substeps):
        k1 = rhs(s, sd)
        k2 = rhs(s + 0.5 * dt * k1[0], sd + 0.5 * dt * k1[1])
        k3 = rhs(s + 0.5 * dt * k2[0], sd + 0.5 * dt * k2[1])
        k4 = rhs(s + dt * k3[0], sd + dt * k3[1])
        s, sd = (x + dt / 6 * (a + 2 * b + 2 * c + d)
                 for x, a, b, c, d in zip((s, sd), k1, k2, k3, k4))
    return s, sd


def sample_update(cfg: LoopConfig, nominal, s, sd, xf, sdd, xf_dot, h, constants=None):
    """The sampled loop's reference after one period ``h`` (SX): the sample's ``s''`` held
    (Algorithms 1 and 2: it is chosen from the measurement at the sample), or for nominal
    execution the profile's own law integrated between samples (:func:`_nominal_sample`)."""
    if cfg.loop.kind != "nominal":
        return _sample_update(s, sd, xf, sdd, xf_dot, h)
    s1, sd1 = _nominal_sample(cfg, nominal, s, sd, h, constants)
    return s1, sd1, xf + h * xf_dot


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
        s1, sd1, xf1 = sample_update(cfg, nominal, s, sd, xf, sdd, xf_dot, h, constants)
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
    :func:`~timescale.codegen.compile.compile_recipe`: a library on disk then loads without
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
    from . import loop_config, loop_data
    return repr(key) + source_hash(sys.modules[__name__], controllers, loop_config, loop_data,
                                   online, profile, rigid_body, spatial, spline, robot_module,
                                   tol)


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


