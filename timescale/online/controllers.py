"""Primary controllers written in the path parameter: ``tau = b1 s'' + b2`` (paper eq. 5).

Both are built symbolically from the *controller's* robot model (the nominal
one; the plant may differ), with diagonal gains ``Kp``, ``Kv``.  With the
reference ``q_r = f(s)``, ``e = q_r - q`` and ``e' = f'(s) s' - q'``:

* feedforward + PD (eqs. 6-7):
  ``b1 = H(f) f'``,
  ``b2 = (H(f) f'' + c(f, f')) s'^2 + D f' s' + g(f) + Kp e + Kv e'``;
* computed torque (eqs. 8-9):
  ``b1 = H(q) f'``,
  ``b2 = H(q) (f'' s'^2 + Kp e + Kv e') + c(q, q') + D q' + g(q)``.

Products ``H w`` come from inverse dynamics without gravity (``ID(q, 0, w)``),
so no mass matrix is formed; computed torque's ``b2`` is one inverse-dynamics pass
with gravity, ``ID(q, q', w) + D q'``, not ``H w + c`` and ``g`` apart.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import TimescaleError
from ..robot.model import Robot

CONTROLLERS = ("computed-torque", "feedforward-pd")


#: The hint when gains are not given: there is no default, since gains that suit one robot
#: and sample period command another past its limits (the UR5's kp 2500, kv 100, once
#: export-c's default for every robot, commanded lab2 96x its torque limits in nominal
#: execution at 1 ms on the exact model; lab2's own 81, 18: 1.1x).
GAINS_HINT = ("computed torque's kp = w^2, kv = 2 w (1/s^2, 1/s) put the tracking error's "
              "poles at -w, with w well below 1/dt; the shipped scenarios use kp 81, kv 18 on "
              "lab2 (paper-fig5) and kp 2500, kv 100 on the ur5 (ur5-payload)")


@dataclass(frozen=True)
class Gains:
    """Diagonal PD gains, one per joint: ``kp`` (1/s^2) and ``kv`` (1/s) for computed
    torque (they multiply the inertia); torque per rad and per rad/s for feedforward-PD."""

    kp: np.ndarray
    kv: np.ndarray

    @classmethod
    def of(cls, kp: float | Sequence[float], kv: float | Sequence[float], n: int) -> Gains:
        out = []
        for name, value in (("kp", kp), ("kv", kv)):
            arr = np.asarray(value, dtype=float).reshape(-1)
            if arr.size == 1:
                arr = np.full(n, float(arr[0]))
            low = arr <= 0 if name == "kp" else arr < 0
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(low):
                why = " (kp = 0 would not pull the robot back to the path)" if name == "kp" else ""
                raise TimescaleError(f"gain {name} = {np.asarray(value).tolist()}: expected one "
                                     f"or {n} finite values {'> 0' if name == 'kp' else '>= 0'}"
                                     + why)
            out.append(arr)
        return cls(*out)

    @classmethod
    def required(cls, kp, kv, n: int, names: tuple[str, str] = ("kp", "kv")) -> Gains:
        """:meth:`of`, refusing a gain not given (None): gains have no default
        (:data:`GAINS_HINT`).  ``names``: what the caller calls them (``--kp``, ...)."""
        missing = [name for name, v in zip(names, (kp, kv)) if v is None]
        if missing:
            raise TimescaleError(f"{' and '.join(missing)} not given: the primary controller's "
                                 "gains have no default (gains that suit one robot and sample "
                                 "period command another past its torque limits)",
                                 hint=GAINS_HINT)
        return cls.of(kp, kv, n)


@dataclass(frozen=True)
class ModelFunctions:
    """What the controllers read of a model: its projection function ``(q, q', q'') ->
    a1..a4`` (:meth:`timescale.robot.model.Robot.projection_function`) and its inverse dynamics
    with friction, ``(q, q', q'') -> H q'' + c + g + D q'`` (SX or numbers alike)."""

    projection: Callable
    inverse_dynamics: Callable

    @classmethod
    def of(cls, robot: Robot) -> ModelFunctions:
        """A robot's own (compiled-in) functions."""
        damping = ca.DM(robot.damping)
        rnea = robot.functions["inverse_dynamics"]
        return cls(robot.projection_function(), lambda q, v, a: rnea(q, v, a) + damping * v)

    @classmethod
    def parametric(cls, robot: Robot, theta, damping) -> ModelFunctions:
        """The functions of ``robot``'s kinematic tree at the inertial parameters ``theta``
        and friction ``damping`` (symbols of a step's data, or numbers): a model that
        changes at run time (Algorithm 3's estimate)."""
        proj = robot.parametric_projection_function()
        tree = robot.tree.parametric(theta)
        return cls(lambda q, w1, w2: proj(q, w1, w2, theta, damping),
                   lambda q, v, a: tree.rnea(q, v, a) + damping * v)


def controller_terms(kind: str, model: Robot | ModelFunctions, kp, kv, f, fd, fdd, sd, q, v):
    """``b1, b2`` (n,) of eq. (5) from the reference ``f(s), f'(s), f''(s)``, the path speed
    ``s'`` and the measured ``q, q'`` (SX or numbers alike).

    Both come from the projection's own function ``(q, q', q'') -> a1..a4``
    (:meth:`timescale.robot.model.Robot.projection_function`): ``a1(q, w) = H(q) w``,
    ``a2(q, v, w) = H(q) w + c(q, v)``, ``a3 = D v``, ``a4 = g(q)`` - except computed
    torque's ``b2 = a2 + a3 + a4``, which is the model's inverse dynamics
    ``ID(q, v, w) = H w + c + g`` (one pass instead of two) plus ``D v``.

    Args:
        kind: ``"computed-torque"`` or ``"feedforward-pd"``.
        model: the controller's (nominal) robot model, or its :class:`ModelFunctions`
            (a parametric model at given parameters: :meth:`ModelFunctions.parametric`).
        kp, kv: the diagonal gains (n,).
    """
    if kind not in CONTROLLERS:
        raise TimescaleError(f"controller {kind!r}: expected one of {', '.join(CONTROLLERS)}")
    fns = ModelFunctions.of(model) if isinstance(model, Robot) else model
    e = f - q
    ed = fd * sd - v
    if kind == "computed-torque":
        b1 = fns.projection(q, fd, fdd)[0]                         # H(q) f'
        b2 = fns.inverse_dynamics(q, v, fdd * sd**2 + kp * e + kv * ed)  # H w + c + g + D q'
    else:
        a1, a2, a3, a4 = fns.projection(f, fd, fdd)
        b1 = a1                                                    # H(f) f'
        b2 = a2 * sd**2 + a3 * sd + a4 + kp * e + kv * ed
    return b1, b2
