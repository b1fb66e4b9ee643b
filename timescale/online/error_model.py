"""The model error as a few numbers ``phi``: :class:`ParameterMap` maps them linearly into
the links' dynamic parameters and the friction (``pi = pi0 + B_pi phi``,
``D = D0 + B_d phi``) - inertia scales per link, a payload on the last link (its 10
dynamic parameters), an added viscous friction per joint - with each entry's prior and
box, and makes an estimate a rigid body for a controller to adopt
(:meth:`ParameterMap.physical`).  :mod:`timescale.online.estimation` estimates ``phi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TimescaleError
from ..robot.model import Robot
from ..robot.regressor import LINK_DYNAMIC_PARAMETERS, dynamic_parameters

#: bounds of an inertia scale's factor ``1 + phi``
SCALE_MIN, SCALE_MAX = 0.2, 5.0


@dataclass(frozen=True)
class ParameterMap:
    """``pi = pi0 + B_pi phi`` and ``D = D0 + B_d phi`` (module doc).

    Build one with :meth:`of`.  ``names`` label the entries of ``phi``; ``prior_std``
    is the prior standard deviation of each; ``lower, upper`` their box.
    """

    robot: Robot
    names: tuple[str, ...]
    b_pi: np.ndarray
    b_d: np.ndarray
    prior_std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    payload_radius: float = 0.0

    @classmethod
    def of(cls, robot: Robot, *, scales: bool = True, payload_max: float = 0.0,
           payload_radius: float = 0.2, friction: bool = False,
           scale_std: float = 0.5) -> ParameterMap:
        """The error model of ``robot``.

        Args:
            scales: one inertia scale per link (the last left out when a payload is
                estimated).
            payload_max: the heaviest payload expected (kg); 0: no payload.
            payload_radius: the farthest its centre of mass may lie from the last joint's
                frame (m), which bounds its first moment and inertia.
            friction: estimate an added viscous friction per joint.
            scale_std: prior standard deviation of a scale.
        """
        n, k = robot.n, LINK_DYNAMIC_PARAMETERS
        pi0 = dynamic_parameters(robot.tree)
        names, cols_pi, cols_d, std, lo, hi = [], [], [], [], [], []
        for i in range(n if (scales and payload_max <= 0) else n - 1 if scales else 0):
            col = np.zeros(n * k)
            col[i * k:(i + 1) * k] = pi0[i * k:(i + 1) * k]
            names.append(f"scale_{robot.joint_names[i]}")
            cols_pi.append(col)
            cols_d.append(np.zeros(n))
            std.append(scale_std)
            lo.append(SCALE_MIN - 1)
            hi.append(SCALE_MAX - 1)
        if payload_max > 0:
            m, r = payload_max, payload_radius
            bounds = [m, m * r, m * r, m * r, *(m * r * r,) * 6]
            for j, label in enumerate(("m", "mcx", "mcy", "mcz", "ixx", "ixy", "iyy", "ixz",
                                       "iyz", "izz")):
                col = np.zeros(n * k)
                col[(n - 1) * k + j] = 1.0
                names.append(f"payload_{label}")
                cols_pi.append(col)
                cols_d.append(np.zeros(n))
                std.append(bounds[j] / 2)
                # about the joint frame a body within r has inertia up to m r^2 about its
                # centre of mass plus m r^2 carried: the box holds every rigid one
                box = bounds[j] * (2 if j >= 4 else 1)
                lo.append(0.0 if j == 0 else -box)
                hi.append(box)
        if friction:
            top = max(float(np.max(robot.damping)), 1e-3)
            for i in range(n):
                col = np.zeros(n)
                col[i] = 1.0
                names.append(f"friction_{robot.joint_names[i]}")
                cols_pi.append(np.zeros(n * k))
                cols_d.append(col)
                std.append(top)
                lo.append(-float(robot.damping[i]))
                hi.append(10 * top)
        if not names:
            raise TimescaleError("ParameterMap: nothing to estimate (scales=False, "
                                 "payload_max=0, friction=False)")
        return cls(robot, tuple(names), np.array(cols_pi).T, np.array(cols_d).T,
                   np.array(std, float), np.array(lo, float), np.array(hi, float),
                   float(payload_radius))

    @property
    def size(self) -> int:
        return len(self.names)

    def pi(self, phi: np.ndarray) -> np.ndarray:
        """The dynamic parameters (10 n,) of the estimated robot."""
        return dynamic_parameters(self.robot.tree) + self.b_pi @ phi

    def damping(self, phi: np.ndarray) -> np.ndarray:
        """Its viscous friction (n,)."""
        return self.robot.damping + self.b_d @ phi

    def at_bounds(self, phi: np.ndarray, tol: float = 1e-6) -> list[str]:
        """What of ``phi`` sits on its bounds (within ``tol`` of the box's width): a scale or
        a friction at either end of its box, the payload's mass at ``payload_max``, and
        ``payload_radius`` when its centre of mass lies on that radius (a payload of no
        mass is not at a bound)."""
        width = self.upper - self.lower
        out = []
        for i, name in enumerate(self.names):
            if name.startswith(("scale_", "friction_")):
                if min(phi[i] - self.lower[i], self.upper[i] - phi[i]) <= tol * width[i]:
                    out.append(name)
            elif name == "payload_m" and self.upper[i] - phi[i] <= tol * width[i]:
                out.append(name)
        if "payload_m" in self.names:
            k = self.names.index("payload_m")
            m = phi[k]
            if m > 1e-9 and (np.linalg.norm(phi[k + 1:k + 4]) / m
                             >= self.payload_radius * (1 - tol)):
                out.append("payload_radius")
        return out

    def physical(self, phi: np.ndarray) -> np.ndarray:
        """``phi`` in its box, with the payload made a rigid body within ``payload_radius``
        of the last joint's frame: its centre of mass ``c = (m c) / m`` at most that far
        (``m c`` scaled back), its inertia about ``c`` positive semi-definite and at most
        ``m r^2`` (eigenvalues clipped).  A box alone lets an early estimate put a 3 kg
        payload's centre of mass 0.8 m out, or a weakly excited inertia go negative; the
        estimated mass matrix can then lose its definiteness, and a computed-torque loop on
        it diverges (measured: ur5 with 6.6 kg at 10 cm, Algorithm 3, the estimate's iyy
        at -0.026 kg m^2: the wrist spun off)."""
        phi = np.clip(phi, self.lower, self.upper)
        if "payload_m" not in self.names:
            return phi
        k = self.names.index("payload_m")
        m = phi[k]
        if m <= 1e-9:
            phi[k + 1:k + 10] = 0.0
            return phi
        r = self.payload_radius
        c = phi[k + 1:k + 4] / m
        far = float(np.linalg.norm(c))
        if far > r:
            c = c * (r / far)
            phi[k + 1:k + 4] = m * c
        ixx, ixy, iyy, ixz, iyz, izz = phi[k + 4:k + 10]
        about_joint = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        shift = m * (c @ c * np.eye(3) - np.outer(c, c))
        vals, vecs = np.linalg.eigh(about_joint - shift)
        if vals.min() >= 0 and vals.max() <= m * r * r:
            return phi
        fixed = (vecs * np.clip(vals, 0.0, m * r * r)) @ vecs.T + shift
        phi[k + 4:k + 10] = [fixed[0, 0], fixed[0, 1], fixed[1, 1], fixed[0, 2], fixed[1, 2],
                             fixed[2, 2]]
        return phi
