"""The inverse dynamics as a linear function of the links' inertial parameters.

``tau = Y(q, q', q'') pi + tau_a(q'')``, with ``pi`` (10 n,) the *dynamic* parameters of
every link in Pinocchio's order and convention (``pinocchio.Inertia.toDynamicParameters``:
``m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz``, the inertia about the
joint frame's origin) and ``tau_a`` the armature's part (rotor inertia, not a link's).
Friction is not part of it (:class:`timescale.robot.model.Robot` adds ``D q'``).

``Y`` is the Jacobian of our symbolic RNEA (:mod:`timescale.robot.rigid_body`) with respect to
``pi`` - exact, since the inverse dynamics is linear in ``pi`` - built as CasADi SX and
compiled once per kinematic tree.  ``tests/test_estimation.py`` holds it to Pinocchio's
own numeric ``computeJointTorqueRegressor``.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from ..codegen.batch import BatchFunction
from ..codegen.compile import c_identifier, compile_function
from ..errors import TimescaleError
from .rigid_body import KinematicTree

#: dynamic parameters per link
LINK_DYNAMIC_PARAMETERS = 10

_REGRESSORS: dict[tuple, BatchFunction] = {}


def dynamic_parameters(tree: KinematicTree) -> np.ndarray:
    """The links' dynamic parameters ``pi`` (10 n,) in Pinocchio's order (module doc)."""
    out = []
    for j in tree.joints:
        m, c = float(j.mass), np.asarray(j.com, float)
        inertia = np.asarray(j.inertia, float) + m * (c @ c * np.eye(3) - np.outer(c, c))
        out += [m, *(m * c), inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2],
                inertia[1, 2], inertia[2, 2]]
    return np.array(out, float)


def inertial_parameters(pi: np.ndarray) -> np.ndarray:
    """The inverse of :func:`dynamic_parameters`: per link mass, centre of mass and inertia
    about it, in :meth:`~timescale.robot.rigid_body.KinematicTree.inertial_parameters`' order
    (what the parametric algorithms read), from ``pi`` (10 n,).  A link's mass must be
    > 0 (its centre of mass is ``m c / m``)."""
    pi = np.asarray(pi, float).reshape(-1, LINK_DYNAMIC_PARAMETERS)
    out = []
    for i, (m, mcx, mcy, mcz, ixx, ixy, iyy, ixz, iyz, izz) in enumerate(pi):
        if not m > 0:
            raise TimescaleError(f"link {i}: mass {m!r}, expected > 0 (kg)")
        c = np.array([mcx, mcy, mcz]) / m
        about_joint = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        r = about_joint - m * (c @ c * np.eye(3) - np.outer(c, c))
        out += [m, *c, r[0, 0], r[0, 1], r[0, 2], r[1, 1], r[1, 2], r[2, 2]]
    return np.array(out, float)


def _tree_of(tree: KinematicTree, pi: ca.SX) -> KinematicTree:
    """``tree`` with its links' inertias given by the dynamic parameters ``pi`` (SX)."""
    joints = []
    for i, j in enumerate(tree.joints):
        t = pi[i * LINK_DYNAMIC_PARAMETERS:(i + 1) * LINK_DYNAMIC_PARAMETERS]
        m, h = t[0], t[1:4]
        about_origin = ca.vertcat(ca.horzcat(t[4], t[5], t[7]), ca.horzcat(t[5], t[6], t[8]),
                                  ca.horzcat(t[7], t[8], t[9]))
        about_com = about_origin - (ca.dot(h, h) * ca.SX.eye(3) - h @ h.T) / m
        joints.append(replace(j, mass=m, com=h / m, inertia=about_com))
    return KinematicTree(joints, tree.gravity)


def regressor_sx(tree: KinematicTree, q: ca.SX, v: ca.SX, a: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``Y`` (n, 10 n) and ``tau_a`` (n,) at ``q, v, a`` as SX (module doc)."""
    pi = ca.SX.sym("pi", LINK_DYNAMIC_PARAMETERS * tree.n)
    tau = _tree_of(tree, pi).rnea(q, v, a)
    pi0 = ca.DM(dynamic_parameters(tree))
    y = ca.substitute(ca.jacobian(tau, pi), pi, pi0)
    offset = ca.substitute(tau, pi, pi0) - y @ pi0
    return ca.simplify(y), offset


def regressor(tree: KinematicTree) -> BatchFunction:
    """``(q, v, a) -> (Y, tau_a)``, compiled once per kinematic tree (the inertias do not
    enter ``Y``): each of shape (n,) / (N, n) in, ``Y`` (n, 10 n) / (N, n, 10 n) out."""
    key = tree.structure()
    if key not in _REGRESSORS:
        n = tree.n
        q, v, a = (ca.SX.sym(k, n) for k in ("q", "v", "a"))
        y, offset = regressor_sx(tree, q, v, a)
        y, offset = ca.cse([y, offset])
        name = c_identifier(f"regressor_{tree.joints[-1].name}_{n}")
        fn = ca.Function(name, [q, v, a], [y, offset], ["q", "v", "a"], ["Y", "tau_a"])
        _REGRESSORS[key] = BatchFunction(compile_function(fn))
    return _REGRESSORS[key]
