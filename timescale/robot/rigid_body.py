"""Symbolic rigid-body algorithms over a kinematic tree taken from Pinocchio.

Pinocchio supplies the tree (parents, joint placements, joint axes, link
inertias, armature); this module builds, as CasADi SX expressions,

* :meth:`KinematicTree.rnea` - inverse dynamics, recursive Newton-Euler,
* :meth:`KinematicTree.crba` - joint-space mass matrix, composite rigid body,
* :meth:`KinematicTree.aba` - forward dynamics, articulated body algorithm,

in Pinocchio's conventions (local frames, linear-angular spatial vectors), so
that they can be checked against ``pinocchio.rnea / crba / aba`` number for
number.  Friction is not part of these: :class:`timescale.robot.model.Robot` adds it.

Coordinates: one scalar per degree of freedom.  A continuous (unbounded
revolute) joint, which Pinocchio stores as ``(cos q, sin q)``, is the angle
``q`` here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..errors import RobotModelError
from . import spatial as sp

#: Pinocchio joint short names that timescale supports, and what they are.
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}

#: A joint placement's rotation entries below this are rounding left by the parser (a
#: URDF ``rpy`` of ``pi/2`` gives ``cos = 2.2e-16``, not 0): they are set to 0.
ROTATION_ZERO = 1e-14


def _symmetric(entry) -> ca.SX:
    """The symmetric 3x3 SX whose entries ``(a, b)``, ``a <= b``, are ``entry(a, b)``."""
    rows = [[None] * 3 for _ in range(3)]
    for a in range(3):
        for b in range(a, 3):
            rows[a][b] = rows[b][a] = entry(a, b)
    return ca.vertcat(*(ca.horzcat(*row) for row in rows))


def _exact_zeros(rotation: np.ndarray) -> np.ndarray:
    """``rotation`` with the entries under :data:`ROTATION_ZERO` set to 0: an angle of
    1e-14 rad is no geometry, but a nonzero constant keeps every product with it in
    the symbolic algorithms (panda: a fifth of the closed-loop step's operations)."""
    return np.where(np.abs(rotation) < ROTATION_ZERO, 0.0, rotation)


@dataclass(frozen=True)
class TreeJoint:
    """One 1-DoF joint of the tree and the link it carries.

    Attributes:
        name: joint name.
        parent: index of the parent joint in the tree (-1 for the base).
        rotation, translation: placement of the joint frame in the parent joint
            frame at zero joint position (3x3, 3; m).
        kind: ``"revolute"`` or ``"prismatic"``.
        axis: unit joint axis in the joint frame (3,).
        unbounded: continuous joint (Pinocchio stores it as cos/sin).
        mass, com, inertia: link mass (kg), centre of mass in the joint frame (m),
            rotational inertia about the com (kg m^2).
        armature: rotor inertia added on the diagonal of the mass matrix.
    """

    name: str
    parent: int
    rotation: np.ndarray
    translation: np.ndarray
    kind: str
    axis: np.ndarray
    unbounded: bool
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    armature: float

    @property
    def subspace(self) -> np.ndarray:
        """Motion subspace ``S`` (6,), linear-angular."""
        z = np.zeros(3)
        return np.concatenate([z, self.axis] if self.kind == "revolute" else [self.axis, z])

    def transform(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Parent-from-joint transform ``(R, p)`` at joint position ``q``."""
        Rp = ca.SX(ca.DM(self.rotation))
        pp = ca.SX(ca.DM(self.translation))
        if self.kind == "revolute":
            return Rp @ sp.axis_rotation(self.axis, q), pp
        return Rp, pp + Rp @ ca.DM(self.axis) * q


def _joint_kind(joint_model, name: str) -> tuple[str, np.ndarray, bool]:
    short = joint_model.shortname()
    kind_map = {
        "JointModelR": ("revolute", False),
        "JointModelRUB": ("revolute", True),
        "JointModelP": ("prismatic", False),
    }
    for prefix, (kind, unbounded) in kind_map.items():
        rest = short[len(prefix):]
        if short.startswith(prefix) and rest in _AXES:
            return kind, np.array(_AXES[rest]), unbounded
    unaligned = {
        "JointModelRevoluteUnaligned": ("revolute", False),
        "JointModelRevoluteUnboundedUnaligned": ("revolute", True),
        "JointModelPrismaticUnaligned": ("prismatic", False),
    }
    if short in unaligned:
        kind, unbounded = unaligned[short]
        # The motion subspace S = (linear, angular) holds the axis; not every
        # binding exposes ``.axis`` (RevoluteUnboundedUnaligned does not).
        data = joint_model.createData()
        q = np.array([1.0, 0.0]) if unbounded else np.zeros(1)
        joint_model.calc(data, q)
        S = np.asarray(data.S, dtype=float).reshape(6)
        axis = S[3:] if kind == "revolute" else S[:3]
        return kind, axis / np.linalg.norm(axis), unbounded
    raise RobotModelError(
        f"joint {name!r} has type {short}, which timescale does not support "
        "(expected a revolute, continuous or prismatic joint about an axis)"
    )


class KinematicTree:
    """A tree of 1-DoF joints with the symbolic algorithms over it.

    Args:
        joints: joints in Pinocchio's order (each parent before its children).
        gravity: gravity acceleration in the base frame (3,), m/s^2.
    """

    def __init__(self, joints: list[TreeJoint], gravity: np.ndarray) -> None:
        self.joints = joints
        self.gravity = np.asarray(gravity, dtype=float)
        self.n = len(joints)

    @classmethod
    def from_pinocchio(cls, model) -> KinematicTree:
        """Extract the tree of a ``pinocchio.Model`` whose joints all have one DoF."""
        joints = []
        for i in range(1, model.njoints):
            jm = model.joints[i]
            name = model.names[i]
            if jm.nv != 1:
                raise RobotModelError(
                    f"joint {name!r} has {jm.nv} degrees of freedom ({jm.shortname()}); "
                    "timescale supports 1-DoF joints only"
                )
            kind, axis, unbounded = _joint_kind(jm, name)
            placement = model.jointPlacements[i]
            inertia = model.inertias[i]
            joints.append(
                TreeJoint(
                    name=name,
                    parent=model.parents[i] - 1,
                    rotation=_exact_zeros(np.array(placement.rotation)),
                    translation=np.array(placement.translation),
                    kind=kind,
                    axis=axis,
                    unbounded=unbounded,
                    mass=float(inertia.mass),
                    com=np.array(inertia.lever),
                    inertia=np.array(inertia.inertia),
                    armature=float(model.armature[jm.idx_v]),
                )
            )
        return cls(joints, np.array(model.gravity.linear))

    # -- inertial parameters as data ----------------------------------------------
    #: Inertial parameters per link: mass, centre of mass (3), rotational inertia about
    #: the com (xx, xy, xz, yy, yz, zz).
    LINK_PARAMETERS = 10

    def inertial_parameters(self) -> np.ndarray:
        """The links' inertial parameters (n * LINK_PARAMETERS,), see :meth:`parametric`."""
        out = []
        for j in self.joints:
            r = np.asarray(j.inertia, float)
            out += [j.mass, *np.asarray(j.com, float), r[0, 0], r[0, 1], r[0, 2], r[1, 1],
                    r[1, 2], r[2, 2]]
        return np.array(out, float)

    def parametric(self, theta: ca.SX) -> KinematicTree:
        """The same tree with its links' inertial parameters the symbols ``theta``
        (n * LINK_PARAMETERS,): every algorithm then takes them as data."""
        joints = []
        for i, j in enumerate(self.joints):
            t = theta[i * self.LINK_PARAMETERS:(i + 1) * self.LINK_PARAMETERS]
            inertia = ca.vertcat(ca.horzcat(t[4], t[5], t[6]), ca.horzcat(t[5], t[7], t[8]),
                                 ca.horzcat(t[6], t[8], t[9]))
            joints.append(replace(j, mass=t[0], com=t[1:4], inertia=inertia))
        return KinematicTree(joints, self.gravity)

    def structure(self) -> tuple:
        """What the tree is without its inertial parameters (a hashable key)."""
        return (tuple((j.name, j.parent, j.rotation.tobytes(), j.translation.tobytes(), j.kind,
                       j.axis.tobytes(), j.unbounded, j.armature) for j in self.joints),
                self.gravity.tobytes())

    # -- kinematics shared by the algorithms ---------------------------------
    def _transforms(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        return [j.transform(q[i]) for i, j in enumerate(self.joints)]

    def placement(self, q: ca.SX, index: int) -> tuple[ca.SX, ca.SX]:
        """Base-from-joint transform ``(R, p)`` of joint ``index`` at ``q`` (the frame
        Pinocchio calls ``oMi``), composed along its chain of parents."""
        chain = []
        while index >= 0:
            chain.append(index)
            index = self.joints[index].parent
        R, p = ca.SX.eye(3), ca.SX.zeros(3)
        for i in reversed(chain):
            Ri, pi = self.joints[i].transform(q[i])
            R, p = R @ Ri, p + R @ pi
        return R, p

    def rnea(self, q: ca.SX, v: ca.SX, a: ca.SX, gravity: bool = True) -> ca.SX:
        """Inverse dynamics ``tau = M(q) a + C(q, v) v + g(q)`` (rigid body and armature).

        Args: q (n,) rad or m; v (n,) rad/s or m/s; a (n,) rad/s^2 or m/s^2;
            gravity: False drops ``g(q)`` (one pass gives ``M a + C v``).
        Returns: tau (n,), N m or N.
        """
        X = self._transforms(q)
        zero = ca.SX.zeros(3)
        vel, acc, frc = [], [], []
        for i, j in enumerate(self.joints):
            R, p = X[i]
            if j.parent < 0:
                vp, wp = zero, zero
                avp = ca.SX(ca.DM(-self.gravity)) if gravity else zero
                awp = zero
            else:
                (vp, wp), (avp, awp) = vel[j.parent], acc[j.parent]
            vi, wi = sp.motion_act_inv(R, p, vp, wp)
            ai, bi = sp.motion_act_inv(R, p, avp, awp)
            u = ca.DM(j.axis)
            if j.kind == "revolute":
                sv, sw = zero, u * v[i]
                sa, sb = zero, u * a[i]
            else:
                sv, sw = u * v[i], zero
                sa, sb = u * a[i], zero
            # bias acceleration of the joint: v_i x (S qdot), with v_i the link velocity
            vi, wi = vi + sv, wi + sw
            cv, cw = sp.motion_cross(vi, wi, sv, sw)
            ai, bi = ai + sa + cv, bi + sb + cw
            vel.append((vi, wi))
            acc.append((ai, bi))
            hf, hn = sp.inertia_apply(j.mass, j.com, j.inertia, vi, wi)
            ff, fn = sp.inertia_apply(j.mass, j.com, j.inertia, ai, bi)
            gf, gn = sp.force_cross(vi, wi, hf, hn)
            frc.append([ff + gf, fn + gn])
        tau = [None] * self.n
        for i in reversed(range(self.n)):
            j = self.joints[i]
            f, n = frc[i]
            u = ca.DM(j.axis)
            tau[i] = ca.dot(u, n if j.kind == "revolute" else f) + j.armature * a[i]
            if j.parent >= 0:
                R, p = X[i]
                pf, pn = sp.force_act(R, p, f, n)
                frc[j.parent][0] = frc[j.parent][0] + pf
                frc[j.parent][1] = frc[j.parent][1] + pn
        return ca.vertcat(*tau)

    def crba(self, q: ca.SX) -> ca.SX:
        """Joint-space mass matrix ``M(q)`` (n x n), composite rigid body algorithm."""
        X = self._transforms(q)
        Xinv = [sp.motion_inv_matrix(R, p) for R, p in X]
        Ic = [ca.SX(sp.spatial_inertia_matrix(j.mass, j.com, j.inertia)) for j in self.joints]
        S = [ca.DM(j.subspace) for j in self.joints]
        M = ca.SX.zeros(self.n, self.n)
        for i in reversed(range(self.n)):
            j = self.joints[i]
            if j.parent >= 0:
                Ic[j.parent] = Ic[j.parent] + Xinv[i].T @ Ic[i] @ Xinv[i]
        for i in range(self.n):
            F = Ic[i] @ S[i]
            M[i, i] = ca.dot(S[i], F) + self.joints[i].armature
            k = i
            while self.joints[k].parent >= 0:
                F = Xinv[k].T @ F
                k = self.joints[k].parent
                M[i, k] = ca.dot(S[k], F)
                M[k, i] = M[i, k]
        return M

    def aba(self, q: ca.SX, v: ca.SX, tau: ca.SX) -> ca.SX:
        """Forward dynamics ``a = M(q)^-1 (tau - C(q, v) v - g(q))``, articulated body algorithm.

        Articulated inertias are kept as 3x3 blocks ``[[M, H], [H^T, J]]`` and moved
        to the parent frame with ``(R, p)`` directly (no dense 6x6 products):
        ``M' = R M R^T``, ``H' = R H R^T - M' [p]x``,
        ``J' = R J R^T + [p]x H~ - H~^T [p]x - [p]x M' [p]x`` with ``H~ = R H R^T``.
        The symmetric blocks are computed on and above the diagonal and mirrored.  (The
        products with ``1 / D`` stay divisions by ``D``: CasADi rewrites ``x * (1 / D)``
        to ``x / D``; forcing products, through an ``r = 1 / D`` CasADi cannot see
        through, made the panda step slower.)

        Args: q, v (n,); tau (n,) N m or N.  Returns: a (n,).
        """
        X = self._transforms(q)
        zero3 = ca.SX.zeros(3)
        vel, cbias, IA, pA = [], [], [], []
        for i, j in enumerate(self.joints):
            R, p = X[i]
            vp, wp = (zero3, zero3) if j.parent < 0 else vel[j.parent]
            vi, wi = sp.motion_act_inv(R, p, vp, wp)
            u = ca.DM(j.axis)
            sv, sw = (zero3, u * v[i]) if j.kind == "revolute" else (u * v[i], zero3)
            vi, wi = vi + sv, wi + sw
            vel.append((vi, wi))
            cbias.append(sp.motion_cross(vi, wi, sv, sw))
            I6 = ca.SX(sp.spatial_inertia_matrix(j.mass, j.com, j.inertia))
            IA.append([I6[:3, :3], I6[:3, 3:], I6[3:, 3:]])
            hf, hn = sp.inertia_apply(j.mass, j.com, j.inertia, vi, wi)
            pA.append(list(sp.force_cross(vi, wi, hf, hn)))
        U, inv, uu = [None] * self.n, [None] * self.n, [None] * self.n
        for i in reversed(range(self.n)):
            j = self.joints[i]
            M, H, J = IA[i]
            ax = ca.DM(j.axis)
            if j.kind == "revolute":  # S = (0, u): U = I S = (H u, J u)
                Uf, Un = H @ ax, J @ ax
                inv[i] = 1 / (ca.dot(ax, Un) + j.armature)
                uu[i] = tau[i] - ca.dot(ax, pA[i][1])
            else:  # S = (u, 0): U = (M u, H^T u)
                Uf, Un = M @ ax, H.T @ ax
                inv[i] = 1 / (ca.dot(ax, Uf) + j.armature)
                uu[i] = tau[i] - ca.dot(ax, pA[i][0])
            U[i] = (Uf, Un)
            if j.parent < 0:
                continue
            d = inv[i]
            Ma = _symmetric(lambda a, b, M=M, Uf=Uf, d=d: M[a, b] - Uf[a] * Uf[b] * d)
            Ja = _symmetric(lambda a, b, J=J, Un=Un, d=d: J[a, b] - Un[a] * Un[b] * d)
            Ha = H - Uf @ (Un * d).T
            cv, cw = cbias[i]
            ud = uu[i] * d
            pf = pA[i][0] + Ma @ cv + Ha @ cw + Uf * ud
            pn = pA[i][1] + Ha.T @ cv + Ja @ cw + Un * ud
            R, p = X[i]
            px = sp.skew(p)
            RM, RJ = R @ Ma, R @ Ja
            Mt = _symmetric(lambda a, b, RM=RM, R=R: ca.dot(RM[a, :].T, R[b, :].T))
            Jt = _symmetric(lambda a, b, RJ=RJ, R=R: ca.dot(RJ[a, :].T, R[b, :].T))
            Ht = R @ Ha @ R.T
            B = Mt @ px
            A = px @ Ht  # Ht^T [p]x = -A^T
            pB = px @ B
            Hp = Ht - B
            Jp = _symmetric(lambda a, b, Jt=Jt, A=A, pB=pB: Jt[a, b] + A[a, b] + A[b, a] - pB[a, b])
            Pm, Ph, Pj = IA[j.parent]
            IA[j.parent] = [Pm + Mt, Ph + Hp, Pj + Jp]
            ff, fn = sp.force_act(R, p, pf, pn)
            pA[j.parent] = [pA[j.parent][0] + ff, pA[j.parent][1] + fn]
        acc, qdd = [None] * self.n, [None] * self.n
        g0 = ca.SX(ca.DM(-self.gravity))
        for i, j in enumerate(self.joints):
            R, p = X[i]
            ap, bp = (g0, zero3) if j.parent < 0 else acc[j.parent]
            ai, bi = sp.motion_act_inv(R, p, ap, bp)
            ai, bi = ai + cbias[i][0], bi + cbias[i][1]
            Uf, Un = U[i]
            qdd[i] = (uu[i] - ca.dot(Uf, ai) - ca.dot(Un, bi)) * inv[i]
            ax = ca.DM(j.axis)
            if j.kind == "revolute":
                bi = bi + ax * qdd[i]
            else:
                ai = ai + ax * qdd[i]
            acc[i] = (ai, bi)
        return ca.vertcat(*qdd)
