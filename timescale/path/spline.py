"""Cubic spline coefficients through waypoints (numpy; done once, before anything symbolic).

The spline is C2: value, first and second derivative are continuous at the
interior knots.  End conditions:

* ``"clamped"`` - given first derivatives at both ends (default zero: the path
  starts and stops with zero path velocity ``dq/ds``);
* ``"natural"`` - zero second derivatives at both ends.
"""

from __future__ import annotations

import numpy as np


def piece(c0, c1, c2, c3, h):
    """``f, f', f''`` of one spline piece ``c0 + c1 h + c2 h^2 + c3 h^3`` at ``h`` (Horner;
    numbers or CasADi symbols alike)."""
    return (c0 + h * (c1 + h * (c2 + h * c3)), c1 + h * (2 * c2 + 3 * h * c3),
            2 * c2 + 6 * h * c3)


def solve_tridiagonal(sub: np.ndarray, diag: np.ndarray, sup: np.ndarray,
                      rhs: np.ndarray) -> np.ndarray:
    """Solve ``A x = rhs`` for a tridiagonal ``A`` by elimination without pivoting (the
    Thomas algorithm), stable for the diagonally dominant systems of a spline.

    Args:
        sub: ``A[k, k-1]`` at ``k`` (K,; ``sub[0]`` unused).
        diag: ``A[k, k]`` (K,).
        sup: ``A[k, k+1]`` at ``k`` (K,; ``sup[-1]`` unused).
        rhs: the right-hand sides (K, n).

    Returns:
        ``x`` (K, n).
    """
    K = diag.size
    c = np.zeros(K)
    d = np.array(rhs, dtype=float)
    beta = diag[0]
    c[0] = sup[0] / beta
    d[0] /= beta
    for k in range(1, K):
        beta = diag[k] - sub[k] * c[k - 1]
        c[k] = sup[k] / beta if k < K - 1 else 0.0
        d[k] = (d[k] - sub[k] * d[k - 1]) / beta
    for k in range(K - 2, -1, -1):
        d[k] -= c[k] * d[k + 1]
    return d


def cubic_coefficients(
    knots: np.ndarray,
    values: np.ndarray,
    end_condition: str = "clamped",
    start_derivative: np.ndarray | None = None,
    end_derivative: np.ndarray | None = None,
) -> np.ndarray:
    """Coefficients ``c`` of shape (K-1, 4, n) so that on ``[t_k, t_{k+1}]``

        f(s) = c[k,0] + c[k,1] h + c[k,2] h^2 + c[k,3] h^3,   h = s - t_k.

    Args:
        knots: strictly increasing ``t`` (K,).
        values: waypoints (K, n).
        end_condition: ``"clamped"`` or ``"natural"``.
        start_derivative, end_derivative: ``df/ds`` at the ends for ``"clamped"`` (n,).
    """
    t = np.asarray(knots, dtype=float)
    y = np.asarray(values, dtype=float)
    K, n = y.shape
    h = np.diff(t)
    # Unknowns: second derivatives m_k at the knots; a tridiagonal system (sub-, main and
    # super-diagonal), solved in O(K) memory and time: no dense K x K matrix.
    sub, diag, sup = np.zeros(K), np.zeros(K), np.zeros(K)
    rhs = np.zeros((K, n))
    slope = np.diff(y, axis=0) / h[:, None]
    sub[1:-1], diag[1:-1], sup[1:-1] = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
    rhs[1:-1] = 6.0 * (slope[1:] - slope[:-1])
    if end_condition == "natural":
        diag[0] = diag[-1] = 1.0
    elif end_condition == "clamped":
        d0 = np.zeros(n) if start_derivative is None else np.asarray(start_derivative, float)
        d1 = np.zeros(n) if end_derivative is None else np.asarray(end_derivative, float)
        diag[0], sup[0] = 2.0 * h[0], h[0]
        rhs[0] = 6.0 * (slope[0] - d0)
        sub[-1], diag[-1] = h[-1], 2.0 * h[-1]
        rhs[-1] = 6.0 * (d1 - slope[-1])
    else:
        raise ValueError(f"end_condition {end_condition!r}: expected 'clamped' or 'natural'")
    m = solve_tridiagonal(sub, diag, sup, rhs)
    c = np.empty((K - 1, 4, n))
    c[:, 0] = y[:-1]
    c[:, 1] = slope - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
    c[:, 2] = m[:-1] / 2.0
    c[:, 3] = (m[1:] - m[:-1]) / (6.0 * h[:, None])
    return c
