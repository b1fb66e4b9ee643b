"""Whether a closed loop's tracking error is stable at its step: :func:`check_stability`.

The primary controller's tracking error ``e = f(s) - q`` obeys, linearised about the path
(per path point, the plant's inertia ``H_p`` and friction ``D_p``, the controller model's
``H_m``, ``D_m``; the reference's own motion is a forcing term that does not change the
stability)::

    computed torque:  H_p e'' = -H_m Kp e - (H_m Kv - D_m) e' - D_p e'
    feedforward-PD:   H_p e'' = -Kp e - Kv e' - D_p e'

(the controller's terms first, the plant's friction last).  The simulator integrates it
in one of two ways, and so does this check, exactly as the step does:

* ``continuous``: RK4 of step ``dt`` with the controller at every stage - one step maps
  ``x = (e, e')`` by ``I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24``;
* ``sampled``: the controller's torque held over the sample while the plant is
  integrated by ``substeps`` RK4 steps (``x_{k+1} = Phi x_k + Gamma u_k``,
  ``u_k = -F x_k``), with a one-sample delay ``u_k = -F x_{k-1}``.

The loop is unstable at its step when that map's spectral radius exceeds 1 at some path
point: then the run is garbage whatever the algorithm does (with ``kp = 1e12`` at 1 ms,
paper-fig5 "reached the end").  The check ignores the torque limits and the on-line
scaling (it is the linear part: a loop it passes may still saturate), and costs about
0.1 s (the projection function, :data:`STABILITY_POINTS` path points).
"""

from __future__ import annotations

import numpy as np

from ..errors import TimescaleError
from .loop_config import LoopConfig

#: Path points (equally spaced in ``s``, ends included) at which the linearised error map
#: is checked: the inertia varies smoothly along a path, 17 points see its range.
STABILITY_POINTS = 17

#: A spectral radius up to ``1 + STABILITY_SLACK`` counts as stable: the round-off of the
#: eigenvalues of a map that is neutral or nearly so (RK4 on an undamped error at 1 ms:
#: 1 - 7e-15).  Small, because it is a growth per step: at a step of 2e-10 s, 1e-9 per
#: step would be an e-fold in 0.2 s.
STABILITY_SLACK = 1e-12


def _inertia(robot, theta, damping, qs: np.ndarray) -> np.ndarray:
    """``H(q)`` (P, n, n) at the rows of ``qs`` (P, n): columns ``a1(q, e_j) = H(q) e_j`` of
    the tree's projection function at inertial parameters ``theta``."""
    fn = robot.parametric_projection_function()
    n = robot.n
    eye, zero = np.eye(n), np.zeros(n)
    return np.array([np.column_stack([np.array(fn(q, eye[j], zero, theta, damping)[0])
                                      .reshape(-1) for j in range(n)]) for q in qs])


def _plants(cfg: LoopConfig):
    """The plants the loop meets (the plant, and the one after a switch)."""
    out = [cfg.plant]
    if cfg.plant_switch is not None:
        out.append(cfg.plant_switch[1])
    return out


def _rk4_polynomial(m: np.ndarray) -> np.ndarray:
    """``I + m + m^2/2 + m^3/6 + m^4/24`` (..., k, k): one RK4 step of ``x' = A x``, ``m = hA``."""
    eye = np.broadcast_to(np.eye(m.shape[-1]), m.shape)
    out, term = eye.copy(), eye
    for k in range(1, 5):
        term = term @ m / k
        out = out + term
    return out


def linearisation(cfg: LoopConfig) -> tuple[np.ndarray, np.ndarray, list]:
    """What the error maps are made of, at the :data:`STABILITY_POINTS` path points:
    ``(s, F, plants)`` with ``s`` (P,), the controller's feedback ``u = -F (e, e')`` (P, n,
    2n) and per plant the inverse of its inertia and its friction over it (P, n, n) each."""
    n = cfg.n
    s = np.linspace(cfg.path.s0, cfg.path.sf, STABILITY_POINTS)
    qs = np.asarray(cfg.path(s)[0], float).reshape(s.size, n)
    if cfg.model_parameters is None:
        theta_m, d_m = cfg.model.tree.inertial_parameters(), cfg.model.damping
    else:
        mp = np.asarray(cfg.model_parameters, float)
        theta_m, d_m = mp[:-n], mp[-n:]
    h_m = _inertia(cfg.model, theta_m, d_m, qs)
    kp, kv = np.diag(cfg.gains.kp), np.diag(cfg.gains.kv)
    if cfg.controller == "computed-torque":
        f_e, f_v = h_m @ kp, h_m @ kv - np.diag(d_m)
    else:
        f_e, f_v = np.broadcast_to(kp, h_m.shape), np.broadcast_to(kv, h_m.shape)
    plants = []
    for plant in _plants(cfg):
        inv = np.linalg.inv(_inertia(plant, plant.tree.inertial_parameters(), plant.damping,
                                     qs))
        plants.append((inv, inv @ np.diag(plant.damping)))
    return s, np.concatenate([f_e, f_v], axis=2), plants


def error_maps(cfg: LoopConfig, dt: float | None = None, lin=None) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """The linearised tracking-error map over one step (module docstring) at the
    :data:`STABILITY_POINTS` path points, for every plant the loop meets: ``(s, maps)``,
    ``s`` (P,), ``maps`` (K, P, m, m) with ``m = 2n`` (``4n`` with a delay).  ``lin``:
    :func:`linearisation` of ``cfg`` (computed if not given)."""
    h = cfg.dt if dt is None else float(dt)
    n = cfg.n
    s, feedback, plants = linearisation(cfg) if lin is None else lin
    f_e, f_v = feedback[..., :n], feedback[..., n:]
    eye, zero = np.broadcast_to(np.eye(n), f_e.shape), np.zeros(f_e.shape)
    eye2 = np.broadcast_to(np.eye(2 * n), (s.size, 2 * n, 2 * n))
    maps = []
    for inv, d_p in plants:
        if cfg.mode == "continuous":
            a = np.block([[zero, eye], [-inv @ f_e, -inv @ f_v - d_p]])
            maps.append(_rk4_polynomial(h * a))
            continue
        step = h / cfg.substeps
        m = step * np.block([[zero, eye], [zero, -d_p]])
        one = _rk4_polynomial(m)
        # the held input's part of one RK4 step: step (I + m/2 + m^2/6 + m^3/24) B
        gain = step * (eye2 + m / 2 + m @ m / 6 + m @ m @ m / 24) @ np.concatenate(
            [zero, inv], axis=1)
        phi, gamma = eye2.copy(), np.zeros(gain.shape)
        for _ in range(cfg.substeps):
            phi, gamma = one @ phi, one @ gamma + gain
        if cfg.delay:
            maps.append(np.block([[phi, -gamma @ feedback], [eye2, np.zeros(phi.shape)]]))
        else:
            maps.append(phi - gamma @ feedback)
    return s, np.array(maps)


def spectral_radius(cfg: LoopConfig, dt: float | None = None, lin=None) -> tuple[float, float]:
    """The largest spectral radius of :func:`error_maps` over the path, and the ``s`` where."""
    s, maps = error_maps(cfg, dt, lin)
    rho = np.abs(np.linalg.eigvals(maps)).max(axis=-1).max(axis=0)   # (P,)
    k = int(np.argmax(rho))
    return float(rho[k]), float(s[k])


def largest_stable_step(cfg: LoopConfig) -> float | None:
    """The longest step (s) up to ``cfg.dt`` at which :func:`spectral_radius` is at most 1
    (bisection to 1 %), or None when the loop is unstable at any step (its continuous
    error dynamics are: a negative damping)."""
    lin = linearisation(cfg)

    def stable(h: float) -> bool:
        return spectral_radius(cfg, h, lin)[0] <= 1 + STABILITY_SLACK

    hi = cfg.dt
    if stable(hi):
        return hi
    lo = hi
    for _ in range(60):          # down to 1e-18 of dt
        lo /= 2
        if stable(lo):
            break
    else:
        return None
    while hi - lo > 0.01 * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def check_stability(cfg: LoopConfig) -> None:
    """Refuse (:class:`~timescale.errors.TimescaleError`) a loop whose linearised tracking
    error grows at its step (:func:`spectral_radius` above 1), naming the gains, the step
    and the growth per step, with the longest stable step as a hint."""
    rho, s = spectral_radius(cfg)
    if rho <= 1 + STABILITY_SLACK:
        return
    g = cfg.gains
    what = ("the RK4 step of the continuous simulation" if cfg.mode == "continuous" else
            "the sample period" + (" (with the one-sample delay)" if cfg.delay else ""))
    h_max = largest_stable_step(cfg)
    fix = ("the loop's linearised error is unstable at any step (the plant's friction is "
           "below the model's by more than kv makes up: raise kv)" if h_max is None else
           f"a step dt <= {h_max:.3g} s, or smaller gains")
    raise TimescaleError(
        f"gains kp = {_short(g.kp)}, kv = {_short(g.kv)} ({cfg.controller}) make the loop "
        f"unstable at dt = {cfg.dt:g} s, {what}: its linearised tracking error grows "
        f"{rho:.3g}-fold per step (at s = {s:.4g})", hint=fix)


def _short(values: np.ndarray) -> str:
    v = np.asarray(values, float)
    return f"{v[0]:g}" if np.all(v == v[0]) else "[" + ", ".join(f"{x:g}" for x in v) + "]"
