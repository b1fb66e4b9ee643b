"""The phase-plane planner's grid (:func:`_grid`; a plan's first one, :func:`plan_grid`)
and the points inside the path it makes nodes of (:func:`corner_points`): the
zero-inertia points and the corners of the speed limit curve, where a cubic cell across
them could not follow the profile however short it were.
"""

from __future__ import annotations

import numpy as np

from ..tolerances import CORNER_STEPS, END_GRADING_LEVELS, GRID_MIN_GAP, ZERO_CROSSING_STEPS
from .assembly import illinois
from .constraints import PathConstraints


def corner_points(constraints: PathConstraints, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The zero-inertia points (inside the path, where some row's ``A_r(s)`` changes sign:
    the paper's ``a1_i(s) = 0``) and the corners of the speed limit curve: where the speed
    bound that sets it passes from one joint to another (two joints' curves
    ``(v_i / f'_i)^2`` cross), both located by Illinois steps on the
    ``cells + 1`` points of a uniform grid.  A slide along that curve has a kink at a
    corner, which a cubic cell across it rounds off by the same ratio however short the
    cell (its ``s''`` jumps there): as nodes, they end the cells of each side."""
    path = constraints.dynamics.path
    s = path.grid(cells + 1)
    rows = constraints.rows(s)
    A = rows.A
    k, r = np.nonzero(np.sign(A[:-1]) * np.sign(A[1:]) < 0)
    singular = np.empty(0)
    if k.size:
        idx = np.arange(k.size)
        singular = np.unique(illinois(lambda m: constraints.rows(m).A[idx, r], s[k],
                                      s[k + 1], A[k, r], A[k + 1, r], ZERO_CROSSING_STEPS))
    corners = np.empty(0)
    j, xv = rows.velocity_binding, rows.x_velocity_joints
    if j is not None and xv is not None and xv.shape[1] > 1:
        k = np.flatnonzero((j[:-1] != j[1:]) & np.isfinite(rows.x_velocity[:-1])
                           & np.isfinite(rows.x_velocity[1:]))
        if k.size:
            a, b = j[k], j[k + 1]   # a sets the curve at s_k, b at s_k+1
            # (as 1 / x, (f'_i / v_i)^2: smooth, and 0 where a joint does not move)
            with np.errstate(divide="ignore"):
                w = 1.0 / xv

            def gap(m):
                with np.errstate(divide="ignore"):
                    y = 1.0 / constraints.rows(m).x_velocity_joints
                return y[np.arange(m.size), b] - y[np.arange(m.size), a]

            corners = np.unique(illinois(gap, s[k], s[k + 1], w[k, b] - w[k, a],
                                         w[k + 1, b] - w[k + 1, a], CORNER_STEPS))
    return singular, corners


def _grid(path, cells: int, extra: np.ndarray | None = None) -> np.ndarray:
    """Cell boundaries: uniform between the path's breakpoints and ``extra`` points,
    which are all nodes.  An extra point closer than GRID_MIN_GAP of a cell to another
    node is dropped (it would make a degenerate cell)."""
    inner = np.asarray(path.breakpoints, float)
    if extra is not None and extra.size:
        gap = GRID_MIN_GAP * (path.sf - path.s0) / cells
        fixed = np.concatenate([[path.s0], inner, [path.sf]])
        keep = np.min(np.abs(extra[:, None] - fixed[None, :]), axis=1) > gap
        extra = extra[keep]
        if extra.size > 1:
            extra = extra[np.concatenate([[True], np.diff(extra) > gap])]
        inner = np.unique(np.concatenate([inner, extra]))
    inner = inner[(inner > path.s0) & (inner < path.sf)]
    edges = np.concatenate([[path.s0], inner, [path.sf]])
    lengths = np.diff(edges)
    counts = np.maximum(1, np.round(cells * lengths / lengths.sum()).astype(int))
    parts = [np.linspace(a, b, c + 1)[:-1] for a, b, c in zip(edges[:-1], edges[1:], counts)]
    s = np.concatenate(parts + [[path.sf]])
    # Graded cells at both ends: starting or stopping at rest, s' ~ sqrt(s - s0) and
    # the viscous term C sqrt(x) is not smooth in x; a first step of h 2^-G keeps the
    # traversal-time error of that singularity at O(h 2^-G) instead of O(h).
    first, last = s[1] - s[0], s[-1] - s[-2]
    grade = 0.5 ** np.arange(1, END_GRADING_LEVELS + 1)
    return np.unique(np.concatenate([s, s[0] + first * grade, s[-1] - last * grade]))


def plan_grid(constraints: PathConstraints, cells: int,
              points: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """A plan's first grid of ``cells`` cells: :func:`_grid` with the zero-inertia points
    and the speed-limit corners as nodes (``points``: :func:`corner_points`' result, when
    the caller has it already).  The planner's, the time estimate's and the re-planner's."""
    singular, corners = corner_points(constraints, cells) if points is None else points
    return _grid(constraints.dynamics.path, cells, np.union1d(singular, corners))

