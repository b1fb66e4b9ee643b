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
so no mass matrix is formed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import TimescaleError
from .paths import Path
from .robot import Robot

CONTROLLERS = ("computed-torque", "feedforward-pd")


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
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise TimescaleError(f"gain {name} = {np.asarray(value).tolist()}: expected one "
                                     f"or {n} finite values >= 0")
            out.append(arr)
        return cls(*out)


def controller_terms(kind: str, model: Robot, path: Path, gains: Gains, s: ca.SX, sd: ca.SX,
                     q: ca.SX, v: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``b1, b2`` (n,) of eq. (5) as SX expressions of ``s, s'`` and the measured ``q, q'``.

    Args:
        kind: ``"computed-torque"`` or ``"feedforward-pd"``.
        model: the controller's (nominal) robot model.
    """
    if kind not in CONTROLLERS:
        raise TimescaleError(f"controller {kind!r}: expected one of {', '.join(CONTROLLERS)}")
    tree = model.tree
    n = model.n
    D = ca.DM(model.damping)
    f, fd, fdd = path.symbolic(s)
    e = f - q
    ed = fd * sd - v
    zero = ca.SX.zeros(n)
    Kp, Kv = ca.DM(gains.kp), ca.DM(gains.kv)
    if kind == "computed-torque":
        b1 = tree.rnea(q, zero, fd, gravity=False)                      # H(q) f'
        b2 = tree.rnea(q, v, fdd * sd**2 + Kp * e + Kv * ed) + D * v    # H w + c + g + D q'
    else:
        b1 = tree.rnea(f, zero, fd, gravity=False)                      # H(f) f'
        b2 = (tree.rnea(f, fd, fdd, gravity=False) * sd**2 + D * fd * sd
              + tree.rnea(f, zero, zero) + Kp * e + Kv * ed)
    return b1, b2
