"""On-line bounds on the path acceleration and the secondary loop (paper sections 4-5).

Each law is written twice, on purpose: as CasADi SX (compiled into the
closed-loop step, :mod:`timescale.simulation.closed_loop`) and in plain Python, equation
by equation (:func:`bounds_reference`, :meth:`SecondaryLoop.reference`), which
the tests run against the generated C.

Bounds (eqs. 10-13), from ``tau_min_i <= b1_i s'' + b2_i <= tau_max_i``::

    alpha_i = (tau_max_i - b2_i)/b1_i if b1_i > 0; (tau_min_i - b2_i)/b1_i if b1_i < 0; +inf if 0
    beta_i  = (tau_min_i - b2_i)/b1_i if b1_i > 0; (tau_max_i - b2_i)/b1_i if b1_i < 0; -inf if 0
    s''_max = min_i alpha_i,   s''_min = max_i beta_i

Algorithm 1 (eq. 22): ``u_s = beta s''_n + (alpha/2)(s'_n^2 - s'^2)``, ``s'' = sat(u_s)``.
Algorithm 2 (eqs. 23-24): ``u_s = beta gamma^2 s''_n + (alpha/2)(gamma^2 s'_n^2 - s'^2)``,
``gamma = max(1 + k x_f, 0)``, ``x_f' = s'(-a x_f + 1 - gamma s'_n / s')`` when
``gamma s'_n / s' > 1``, else ``s'(-a x_f)``.  ``sat`` clips to the bounds.

Where they conflict (``s''_min > s''_max``: no ``s''`` keeps every torque in its
limits) the paper takes ``s'' = u_s`` (``conflict="paper"``).  The default,
``conflict="pareto"``, clips ``u_s`` to ``[s''_max, s''_min]`` instead: every ``s''``
in that interval is Pareto-optimal (moving it down violates the lower bounds more,
moving it up the upper ones), and an ``s''`` outside it violates every limit the
nearer end violates, by more.  Measured (Algorithm 2, the reference starting on its
profile): ur5-demo with an unmodelled 3 / 5 / 8 kg payload, README gains, max path
error 2.88 / 3.09 / 3.16 rad with ``"paper"``, 0.10 / 0.14 / 0.13 rad with
``"pareto"``; the paper's case (lab2, +5 % mass) 0.0092 with ``"paper"``, 0.018 with
``"pareto"`` - its conflicts sit at a zero-inertia point, where tracking ``u_s`` does
better - so the paper's scenarios keep the paper's rule.

``b1_i = 0`` means ``|b1_i| <= eps_i`` (a zero-inertia point of the controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from ..errors import TimescaleError

ALGORITHMS = ("nominal", "alg1", "alg2")
#: what a run may name: the secondary loops, and Algorithm 3 (:mod:`timescale.simulation.adaptive`),
#: which runs over Algorithm 2
RUN_ALGORITHMS = (*ALGORITHMS, "alg3")
CONFLICT_RULES = ("pareto", "paper")


def bounds_sx(b1, b2, tau_lo, tau_hi, eps) -> tuple[ca.SX, ca.SX]:
    """``s''_min, s''_max`` of eqs. (11)-(13) as SX (inputs (n,) each)."""
    n = b1.shape[0]
    upper, lower = [], []
    for i in range(n):
        pos, neg = b1[i] > eps[i], b1[i] < -eps[i]
        safe = ca.if_else(pos + neg, b1[i], 1)
        up = (tau_hi[i] - b2[i]) / safe
        dn = (tau_lo[i] - b2[i]) / safe
        upper.append(ca.if_else(pos, up, ca.if_else(neg, dn, ca.inf)))
        lower.append(ca.if_else(pos, dn, ca.if_else(neg, up, -ca.inf)))
    return ca.mmax(ca.vertcat(*lower)), ca.mmin(ca.vertcat(*upper))


def bounds_reference(b1, b2, tau_lo, tau_hi, eps) -> tuple[float, float]:
    """Plain-Python eqs. (11)-(13): ``s''_min, s''_max``."""
    alpha, beta = [], []
    for i in range(len(b1)):
        if b1[i] > eps[i]:
            alpha.append((tau_hi[i] - b2[i]) / b1[i])
            beta.append((tau_lo[i] - b2[i]) / b1[i])
        elif b1[i] < -eps[i]:
            alpha.append((tau_lo[i] - b2[i]) / b1[i])
            beta.append((tau_hi[i] - b2[i]) / b1[i])
        else:
            alpha.append(math.inf)
            beta.append(-math.inf)
    return max(beta), min(alpha)


@dataclass(frozen=True)
class SecondaryLoop:
    """The secondary loop that shapes the reference ``s, s', s''``.

    Attributes:
        kind: ``"nominal"`` (follow the nominal profile unsaturated, eq. 21 with
            ``beta = 1``: the nominal time law), ``"alg1"``, ``"alg2"``.
        alpha: velocity-profile tracking rate, 1/(unit of s) (eq. 21).
        beta: weight of the nominal path acceleration (1: track, 0: low-pass).
        k, a: Algorithm 2's filter constants (eq. 24), per unit of s.
        conflict: ``"pareto"`` or ``"paper"``, the ``s''`` taken where the bounds
            conflict (see the module docstring).
    """

    kind: str = "alg2"
    alpha: float = 20.0
    beta: float = 1.0
    k: float = 4.0
    a: float = 0.05
    conflict: str = "pareto"

    def __post_init__(self) -> None:
        if self.conflict not in CONFLICT_RULES:
            raise TimescaleError(f"conflict rule {self.conflict!r}: expected one of "
                                 f"{', '.join(CONFLICT_RULES)}")
        if self.kind not in ALGORITHMS:
            raise TimescaleError(f"algorithm {self.kind!r}: expected one of "
                                 f"{', '.join(ALGORITHMS)}")
        for name in ("alpha", "beta", "k", "a"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise TimescaleError(f"{name} = {value!r}: expected a finite number >= 0")
        if self.beta > 1:   # eq. (21): 1 tracks the nominal s'', 0 low-passes s'^2
            raise TimescaleError(f"beta = {self.beta!r}: expected a weight from 0 (low-pass "
                                 "the nominal speed) to 1 (track its path acceleration)")

    @property
    def constants(self) -> tuple[float, float, float, float]:
        """``(alpha, beta, k, a)``: the numbers the generated step takes as data."""
        return (self.alpha, self.beta, self.k, self.a)

    def sx(self, sd, xf, sdn, sddn, smin, smax, constants=None):
        """``(s'', x_f', gamma, u_s)`` as SX, from the state and the bounds.

        ``constants``: ``(alpha, beta, k, a)`` as SX (the step's data), default this
        loop's numbers."""
        alpha, beta, k, a = self.constants if constants is None else constants
        if self.kind == "nominal":
            us = sddn + 0.5 * alpha * (sdn**2 - sd**2)
            return us, ca.SX(0), ca.SX(1), us
        # (gamma held at >= 0: below, gamma^2 would speed the reference up again)
        gamma = ca.fmax(1 + k * xf, 0) if self.kind == "alg2" else ca.SX(1)
        us = beta * gamma**2 * sddn + 0.5 * alpha * (gamma**2 * sdn**2 - sd**2)
        # at rest the reference cannot brake: its braking feedforward is dropped, and the
        # speed term carries it on (else it stops for good short of a braking end)
        us = ca.if_else(sd <= 0, ca.fmax(us, 0.5 * alpha * gamma**2 * sdn**2), us)
        conflict = smin > smax
        pick = ca.fmin(ca.fmax(us, smax), smin) if self.conflict == "pareto" else us
        sdd = ca.if_else(conflict, pick, ca.fmin(ca.fmax(us, smin), smax))
        if self.kind == "alg2":
            lag = gamma * sdn > sd  # gamma s'_n / s' > 1, written without dividing by s'
            xf_dot = -a * sd * xf + ca.if_else(lag, sd - gamma * sdn, 0)
        else:
            xf_dot = ca.SX(0)
        return sdd, xf_dot, gamma, us

    def reference(self, sd, xf, sdn, sddn, smin, smax):
        """Plain-Python twin of :meth:`sx`: eqs. (22)-(24) line by line."""
        if self.kind == "nominal":
            us = sddn + 0.5 * self.alpha * (sdn**2 - sd**2)  # eq. (21), beta = 1, unbounded
            return us, 0.0, 1.0, us
        gamma = max(1 + self.k * xf, 0.0) if self.kind == "alg2" else 1.0
        us = self.beta * gamma**2 * sddn + 0.5 * self.alpha * (gamma**2 * sdn**2 - sd**2)
        if sd <= 0:  # at rest: no braking feedforward, the speed term carries it on
            us = max(us, 0.5 * self.alpha * gamma**2 * sdn**2)
        if smin > smax and self.conflict == "paper":
            sdd = us                        # conflicting bounds: the paper's choice
        elif smin > smax:
            sdd = min(max(us, smax), smin)  # conflicting: the nearest Pareto-optimal s
        else:
            sdd = min(max(us, smin), smax)  # sat(u_s, s''_min, s''_max)
        if self.kind == "alg2":
            xf_dot = -self.a * sd * xf + (sd - gamma * sdn if gamma * sdn > sd else 0.0)
        else:
            xf_dot = 0.0
        return sdd, xf_dot, gamma, us

