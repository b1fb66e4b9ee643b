"""The phase-plane planner's two building blocks on a grid, in the planner core
(:mod:`timescale.planning.core`): the maximum velocity curve (:func:`max_velocity_curve`,
``mvc_kernel.c``) and the sweeps (:func:`_scan`: one forward or backward integration over
every cell, ``sweep_kernel.c``), with :class:`SweepMemo` re-using both between the rounds
of one plan where their inputs did not change.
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
from .core import library, struct


def max_velocity_curve(rows: ConstraintRows, eps: np.ndarray) -> np.ndarray:
    """``x_mvc(s) = max s'^2`` with ``u_min <= u_max`` and the velocity limits (N,).

    Every bound on ``s''`` is a quadratic in ``z = s'`` (friction enters as
    ``C z``), so each pair of rows (upper bound of one, lower bound of the
    other) meets where a quadratic in ``z`` vanishes: the MVC is the smallest
    such root over all pairs, rows that do not involve ``s''`` (``|A| <= eps``, (R,)),
    the velocity limit and :data:`~timescale.tolerances.MVC_X_CAP` (``core.h``:
    ``ts_mvc``).  Points where even ``s' = 0`` is infeasible get ``-1``.
    """
    f = np.ascontiguousarray
    arrays = {k: f(getattr(rows, k), dtype=float) for k in ("A", "B", "C", "D", "lo", "hi",
                                                            "x_velocity")}
    arrays["eps"] = f(eps, dtype=float)
    N = rows.s.size
    out = np.empty(N)
    if N:
        library().ts_mvc(struct("ts_rows", N=N, R=rows.n_rows, **arrays), MVC_X_CAP,
                         ROUND_OFF_RELATIVE, out.ctypes.data)
    return out


def _coef_stack(rows: ConstraintRows, idx_a, idx_m, idx_b) -> np.ndarray:
    """(cells, 12 R): A, B, C, D at each cell's start, middle and end, as the step reads them."""
    per_point = np.hstack([rows.A, rows.B, rows.C, rows.D])
    return np.hstack([np.take(per_point, i, axis=0) for i in (idx_a, idx_m, idx_b)])


def _reversed_stack(coef: np.ndarray) -> np.ndarray:
    """The :func:`_coef_stack` of the same cells in reverse, each read from its end
    (start and end swapped: the backward sweep's) - the same numbers, re-arranged."""
    third = coef.shape[1] // 3
    back = coef[::-1]
    return np.hstack([back[:, 2 * third:], back[:, third:2 * third], back[:, :third]])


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
            x = max_velocity_curve(rows, eps)
        else:
            old_key, old_x = self.mvc
            j = np.clip(np.searchsorted(old_key[:, 0], rows.s), 0, old_key.shape[0] - 1)
            same = (old_key[j] == key).all(axis=1)
            x = np.where(same, old_x[j], 0.0)
            new = np.flatnonzero(~same)
            if new.size:
                x[new] = max_velocity_curve(rows.take(new), eps)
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


def _scan(direction: str, x0, coef, rows, eps, h, cap):
    """One sweep (``direction`` "forward" or "backward") over the cells of ``coef``:
    ``x_next, x_free, stiff`` per step (``core.h``: ``ts_sweep``)."""
    N, R = coef.shape[0], rows.n_rows
    out = [np.empty(N) for _ in range(3)]
    data = [np.ascontiguousarray(a, float) for a in (coef, rows.lo, rows.hi, eps, h, cap)]
    library().ts_sweep(N, R, int(direction == "forward"), float(x0),
                       *(a.ctypes.data for a in data), float(STIFF_STEP),
                       IMPLICIT_SOLVE_STEPS, *(o.ctypes.data for o in out))
    return out[0], out[1], out[2] > 0.5
