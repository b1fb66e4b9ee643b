"""The phase-plane planner's two building blocks on a grid: the maximum velocity curve
(:func:`max_velocity_curve`, the smallest root over pairs of rows per node; its generated
C twin :func:`max_velocity_curve_c`) and the sweeps (:func:`_scan`: one forward or
backward integration over every cell, in the hand-written ``sweep_kernel.c`` or the
generated step it stands in for), with :class:`SweepMemo` re-using both between the
rounds of one plan where their inputs did not change.
"""

from __future__ import annotations

import numpy as np

from ..tolerances import (
    IMPLICIT_SOLVE_STEPS,
    MVC_X_CAP,
    ROUND_OFF_RELATIVE,
    STIFF_STEP,
)
from .constraints import ConstraintRows
from .sweep_code import mvc_function, step_functions, sweep_kernel


def _feasible(rows, x, eps):
    umin, umax, static = rows.sddot_bounds(x, eps)
    tol = ROUND_OFF_RELATIVE * (1.0 + np.abs(umin) + np.abs(umax))
    return (umin <= umax + tol) & static & (x <= rows.x_velocity)


def _first_positive_root(a, b, c):
    """Smallest root z > 0 of ``a z^2 + b z + c`` (inf where none), elementwise."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        # numerically stable pair of roots
        qq = -0.5 * (b + np.copysign(sq, b))
        r1 = np.where(a != 0, qq / a, np.where(b != 0, -c / b, np.nan))
        r2 = np.where(qq != 0, c / qq, np.nan)
    r1 = np.where(np.isfinite(r1) & (r1 > 0), r1, np.inf)
    r2 = np.where(np.isfinite(r2) & (r2 > 0), r2, np.inf)
    return np.minimum(r1, r2)


def max_velocity_curve(rows: ConstraintRows, eps: np.ndarray) -> np.ndarray:
    """``x_mvc(s) = max s'^2`` with ``u_min <= u_max`` and the velocity limits (N,).

    Every bound on ``s''`` is a quadratic in ``z = s'`` (friction enters as
    ``C z``), so each pair of rows (upper bound of one, lower bound of the
    other) meets where a quadratic in ``z`` vanishes: the MVC is the smallest
    such root over all pairs, rows that do not involve ``s''``, and the velocity
    limit.  Points where even ``s' = 0`` is infeasible get ``-1``.
    """
    N = rows.s.size
    ok0 = _feasible(rows, np.zeros(N), eps)
    pos, neg = rows.A > eps, rows.A < -eps
    safe = np.where(pos | neg, rows.A, 1.0)
    # upper and lower bounds as p + q z + w z^2 (inf / -inf where A ~ 0)
    top = np.where(pos, rows.hi, rows.lo)
    bot = np.where(pos, rows.lo, rows.hi)
    q, w = -rows.C / safe, -rows.B / safe
    p_up, p_lo = (top - rows.D) / safe, (bot - rows.D) / safe
    active = pos | neg
    a = w[:, :, None] - w[:, None, :]
    b = q[:, :, None] - q[:, None, :]
    c = p_up[:, :, None] - p_lo[:, None, :]
    roots = _first_positive_root(a, b, c)
    both = active[:, :, None] & active[:, None, :]
    z = np.where(both, roots, np.inf).min(axis=(1, 2))
    # rows that bound s' only: lo <= B z^2 + C z + D <= hi
    for lim, sign in ((rows.hi, 1.0), (rows.lo, -1.0)):
        r = _first_positive_root(-sign * rows.B, -sign * rows.C, sign * (lim - rows.D))
        z = np.minimum(z, np.where(active, np.inf, r).min(axis=1))
    x = np.minimum(np.minimum(z, np.sqrt(MVC_X_CAP)) ** 2, rows.x_velocity)
    return np.where(ok0, x, -1.0)


def max_velocity_curve_c(rows: ConstraintRows, eps: np.ndarray) -> np.ndarray:
    """:func:`max_velocity_curve` in generated C (one call for the whole grid)."""
    fn = mvc_function(rows.n_rows)
    inputs = [np.ascontiguousarray(v) for v in (rows.A, rows.B, rows.C, rows.D, rows.lo,
                                                rows.hi, eps, rows.x_velocity[:, None])]
    return fn.batch(inputs, rows.s.size)[0][:, 0]


def _coef_stack(rows: ConstraintRows, idx_a, idx_m, idx_b) -> np.ndarray:
    """(cells, 12 R): A, B, C, D at each cell's start, middle and end, as the step reads them."""
    per_point = np.hstack([rows.A, rows.B, rows.C, rows.D])
    return np.hstack([per_point[idx_a], per_point[idx_m], per_point[idx_b]])


class SweepMemo:
    """What the rounds of one plan share: the last maximum velocity curve and the last
    sweep each way, with their inputs.  A round evaluates the MVC only at the nodes
    whose rows changed, and a sweep only from its first step whose inputs changed (a
    step's result depends on its inputs and the state before it, nothing else): the
    same numbers, bitwise, for less work when a round changes the limits in a few
    places.  The limits' boxes (``lo, hi``) and ``eps`` are the same for every round."""

    def __init__(self) -> None:
        self.mvc: tuple[np.ndarray, np.ndarray] | None = None
        self.scans: dict[str, tuple] = {}

    def max_velocity_curve(self, rows: ConstraintRows, eps: np.ndarray) -> np.ndarray:
        key = np.column_stack([rows.s, rows.A, rows.B, rows.C, rows.D, rows.x_velocity])
        if self.mvc is None:
            x = max_velocity_curve_c(rows, eps)
        else:
            old_key, old_x = self.mvc
            j = np.clip(np.searchsorted(old_key[:, 0], rows.s), 0, old_key.shape[0] - 1)
            same = (old_key[j] == key).all(axis=1)
            x = np.where(same, old_x[j], 0.0)
            new = np.flatnonzero(~same)
            if new.size:
                x[new] = max_velocity_curve_c(rows.take(new), eps)
        self.mvc = (key, x)
        return x

    def scan(self, step: str, x0, coef, rows, eps, h, cap):
        """:func:`_scan`, resumed after the steps that are as last time."""
        old = self.scans.get(step)
        start = 0
        if old is not None and old[0] == x0:
            n = min(coef.shape[0], old[1].shape[0])
            same = (old[1][:n] == coef[:n]).all(axis=1) & (old[2][:n] == h[:n]) & (
                old[3][:n] == cap[:n])
            start = int(np.argmin(same)) if not same.all() else n
        if start == 0:
            out = _scan(step, x0, coef, rows, eps, h, cap)
        else:
            done = tuple(a[:start] for a in old[4])
            if start == coef.shape[0]:
                out = done
            else:
                rest = _scan(step, float(done[0][-1]), coef[start:], rows, eps, h[start:],
                             cap[start:])
                out = tuple(np.concatenate([a, b]) for a, b in zip(done, rest))
        self.scans[step] = (x0, coef, h, cap, out)
        return out


#: run the sweeps through sweep_kernel.c where it builds (False: the generated step,
#: its reference)
USE_SWEEP_KERNEL = True


def _scan(direction: str, x0, coef, rows, eps, h, cap):
    """One sweep (``direction`` "forward" or "backward") over the cells of ``coef``:
    ``x_next, x_free, stiff`` per step, by :func:`~timescale.planning.sweep_code.sweep_kernel`, or
    by the generated step (its reference, and where no C compiler builds the kernel -
    which then need not be compiled at all)."""
    lo, hi = np.ascontiguousarray(rows.lo), np.ascontiguousarray(rows.hi)
    kernel = sweep_kernel() if USE_SWEEP_KERNEL else None
    if kernel is not None:
        N, R = coef.shape[0], rows.n_rows
        out = [np.empty(N) for _ in range(3)]
        data = [np.ascontiguousarray(a, float) for a in (coef, lo, hi, eps, h, cap)]
        kernel.ts_sweep(N, R, int(direction == "forward"), float(x0),
                        *(a.ctypes.data for a in data), float(STIFF_STEP),
                        IMPLICIT_SOLVE_STEPS, *(o.ctypes.data for o in out))
        return out[0], out[1], out[2] > 0.5
    step = step_functions(rows.n_rows)[0 if direction == "forward" else 1]
    inputs = [coef, lo, hi, np.ascontiguousarray(eps), np.ascontiguousarray(h[:, None]),
              np.ascontiguousarray(cap[:, None])]
    out, free, stiff = step.scan(np.array([x0]), inputs, coef.shape[0])
    return out[:, 0], free[:, 0], stiff[:, 0] > 0.5
