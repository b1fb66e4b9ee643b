"""Spatial algebra on CasADi SX, in Pinocchio's conventions.

A rigid transform is a pair ``(R, p)``: it maps coordinates of a child frame
into the parent frame, ``x_parent = R x_child + p`` (Pinocchio's ``liMi``).
Spatial motion vectors are ``(v, w)`` (linear first, then angular) and spatial
forces ``(f, n)``, both as 3-vectors, so that the recursive algorithms work on
3-vectors and 3x3 matrices rather than dense 6x6 ones.  The 6x6 forms are given
for the composite-rigid-body algorithm.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

SXLike = ca.SX


def skew(u: SXLike) -> SXLike:
    """Cross-product matrix ``[u]x`` of a 3-vector, so that ``[u]x w = u x w``."""
    return ca.vertcat(
        ca.horzcat(0, -u[2], u[1]),
        ca.horzcat(u[2], 0, -u[0]),
        ca.horzcat(-u[1], u[0], 0),
    )


def axis_rotation(axis: np.ndarray, angle: SXLike) -> SXLike:
    """Rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues' formula).

    For an axis along x, y or z the zero entries of ``axis`` are exact, so the
    SX expression keeps only the cos/sin terms of the elementary rotation.
    """
    k = ca.SX(skew(ca.DM(axis)))
    return ca.SX.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def motion_act_inv(R: SXLike, p: SXLike, v: SXLike, w: SXLike) -> tuple[SXLike, SXLike]:
    """Express a parent-frame motion ``(v, w)`` in the child frame: ``M^-1 . (v, w)``."""
    return R.T @ (v - ca.cross(p, w)), R.T @ w


def force_act(R: SXLike, p: SXLike, f: SXLike, n: SXLike) -> tuple[SXLike, SXLike]:
    """Express a child-frame force ``(f, n)`` in the parent frame: ``M . (f, n)``."""
    Rf = R @ f
    return Rf, ca.cross(p, Rf) + R @ n


def motion_cross(v: SXLike, w: SXLike, mv: SXLike, mw: SXLike) -> tuple[SXLike, SXLike]:
    """Spatial motion cross product ``(v, w) x (mv, mw)``."""
    return ca.cross(w, mv) + ca.cross(v, mw), ca.cross(w, mw)


def force_cross(v: SXLike, w: SXLike, f: SXLike, n: SXLike) -> tuple[SXLike, SXLike]:
    """Spatial force cross product ``(v, w) x* (f, n)``."""
    return ca.cross(w, f), ca.cross(w, n) + ca.cross(v, f)


def inertia_apply(
    mass: float, com: np.ndarray, inertia_com: np.ndarray, v: SXLike, w: SXLike
) -> tuple[SXLike, SXLike]:
    """Momentum ``I (v, w)`` of a body of ``mass`` (kg) with centre of mass ``com`` (m,
    body frame) and rotational inertia ``inertia_com`` (kg m^2, about the com); numbers,
    or SX symbols (a parametric body)."""
    c = com if isinstance(com, ca.SX) else ca.DM(com)
    Ic = inertia_com if isinstance(inertia_com, ca.SX) else ca.DM(inertia_com)
    f = mass * (v - ca.cross(c, w))
    n = Ic @ w + ca.cross(c, f)
    return f, n


def motion_inv_matrix(R: SXLike, p: SXLike) -> SXLike:
    """6x6 matrix of ``M^-1`` acting on motion vectors (parent to child coordinates)."""
    Rt = R.T
    z = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(Rt, -Rt @ skew(p)), ca.horzcat(z, Rt))


def spatial_inertia_matrix(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """6x6 spatial inertia at the body origin, linear-angular ordering (Pinocchio's); an SX
    matrix for a parametric body (SX mass, com, inertia)."""
    if isinstance(com, ca.SX):
        cx = skew(com)
        top = ca.horzcat(mass * ca.SX.eye(3), -mass * cx)
        return ca.vertcat(top, ca.horzcat(mass * cx, inertia_com - mass * cx @ cx))
    c = np.asarray(com, dtype=float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    top = np.hstack([mass * np.eye(3), -mass * cx])
    bottom = np.hstack([mass * cx, np.asarray(inertia_com) - mass * cx @ cx])
    return np.vstack([top, bottom])
