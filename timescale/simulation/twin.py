"""The closed loop in plain Python (:func:`reference_run`): the secondary loop and the
bounds equation by equation (:mod:`timescale.online.scaling`), the controller and the plant
through CasADi's VM, step by step - the twin the tests hold the generated C step of
:mod:`timescale.simulation.closed_loop` to (1e-10).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..online.controllers import controller_terms
from ..online.scaling import bounds_reference
from .closed_loop import RunRecord, controller_model, disturbance_inputs
from .loop_config import LoopConfig, initial_state


def reference_run(cfg: LoopConfig, steps: int, z0: np.ndarray | None = None,
                  w: np.ndarray | None = None) -> RunRecord:
    """The same closed loop in plain Python: the secondary loop and the bounds eq. by eq.
    (:mod:`timescale.online.scaling`), the controller and the plant through CasADi's VM."""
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

    def nominal_sample(s, sd):  # closed_loop._nominal_sample: RK4 of eq. 21 over h
        def rhs(s_, sd_):
            if s_ >= sf:
                return 0.0, 0.0
            sdn, sddn = (float(x) for x in prof.at(min(max(s_, s0), sf)))
            sdd = cfg.loop.reference(sd_, 0.0, sdn, sddn, 0.0, 0.0)[0]
            return sd_, max(sdd, 0.0) if sd_ <= 0 else sdd
        dt = h / cfg.substeps
        for _ in range(cfg.substeps):
            k1 = rhs(s, sd)
            k2 = rhs(s + 0.5 * dt * k1[0], sd + 0.5 * dt * k1[1])
            k3 = rhs(s + 0.5 * dt * k2[0], sd + 0.5 * dt * k2[1])
            k4 = rhs(s + dt * k3[0], sd + dt * k3[1])
            s, sd = (x + dt / 6 * (a + 2 * b + 2 * c + d)
                     for x, a, b, c, d in zip((s, sd), k1, k2, k3, k4))
        return s, sd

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
            if cfg.loop.kind == "nominal":  # the profile's law between samples
                s1, sd1 = nominal_sample(s, sd)
            else:                           # the sample's s'' held
                s1, sd1 = s + h * sd + 0.5 * h**2 * sdd, sd + h * sdd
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
