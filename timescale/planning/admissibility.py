"""Admissibility of a profile between its nodes (the back-off that secures it is
:mod:`timescale.planning.margins`).

A planner's sweeps make the limits hold at their nodes; the profile the user
gets is the cubic ``x(s)`` between them, with ``s'' = (1/2) dx/ds``.  This module
evaluates every constraint row on that representation at
:data:`~timescale.tolerances.CERTIFY_POINTS_PER_CELL` points of every cell of the
planner's grid (both one-sided ends included, and every node the planner inserted),
with the coefficients of the *original* limits:

    ratio_r = (A_r s'' + B_r x + C_r sqrt(x) + D_r) / hi_r   (or / lo_r when negative)
    velocity ratio = sqrt(x / x_velocity)

Where a cell exceeds 1, :class:`~timescale.planning.margins.Margins` tightens the limits
the sweeps see in that cell and its neighbours (by scaling the row's coefficients by
``1 / (1 - mu)``, which is the box ``(1 - mu) [lo, hi]``), and the planner sweeps again:
the profile backs off only where its cubic cells overshoot, and the time this costs is
reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tolerances import (
    CERTIFY_POINTS_PER_CELL,
)
from .constraints import ConstraintRows, PathConstraints
from .core import library
from .profile import PathProfile


@dataclass(frozen=True)
class SubGrid:
    """The planner's grid ``s`` (N+1,) with ``m`` points per cell: ``points`` (m N + 1,)."""

    s: np.ndarray
    m: int
    points: np.ndarray

    @classmethod
    def build(cls, s: np.ndarray, m: int = CERTIFY_POINTS_PER_CELL) -> SubGrid:
        h = np.diff(s)
        j = np.arange(m) / m
        inner = (s[:-1, None] + j[None, :] * h[:, None]).reshape(-1)
        return cls(s, m, np.concatenate([inner, s[-1:]]))

    @property
    def nodes(self) -> np.ndarray:
        """Indices of the grid nodes in :attr:`points`."""
        return np.arange(0, self.points.size, self.m)

    @property
    def mids(self) -> np.ndarray:
        """Indices of the cell middles in :attr:`points`."""
        return np.arange(self.m // 2, self.points.size - 1, self.m)

    def halves(self) -> tuple[SubGrid, np.ndarray]:
        """The grid with its nodes and cell middles only (``m = 2``: the points the
        sweeps read, the same values), and their indices in :attr:`points`."""
        if self.m % 2:
            raise ValueError(f"a sub-grid of {self.m} points per cell has no middles")
        idx = np.arange(0, self.points.size, self.m // 2)
        return SubGrid(self.s, 2, self.points[idx]), idx


@dataclass(frozen=True)
class Certificate:
    """How far a profile exceeds its limits between nodes.

    ``excess`` (M, R): per profile cell and row, ``max(ratio) - 1`` where positive;
    ``velocity_excess`` (M,): the same for the joint-velocity limit;
    ``max_ratio``: the largest ratio found (any row), at ``worst_s``, row ``worst_row``
    (``-1``: the velocity limit).  ``cells``: what a next round's :func:`certify`
    re-uses (per profile cell: its data and its results).
    """

    excess: np.ndarray
    velocity_excess: np.ndarray
    max_ratio: float
    worst_s: float
    worst_row: int
    cells: _CellResults | None = None

    def holds(self, tol: float) -> bool:
        return self.max_ratio <= 1 + tol


@dataclass(frozen=True)
class _CellResults:
    """Per profile cell (M,): its key (grid cell ends, own ends, cubic, slide or not),
    and its largest row ratio (where, which row) and velocity ratio (where)."""

    key: np.ndarray
    excess: np.ndarray
    velocity_excess: np.ndarray
    top: np.ndarray
    top_s: np.ndarray
    top_row: np.ndarray
    vtop: np.ndarray
    vtop_s: np.ndarray


#: Points (as ``tau``) at which a cell the planner inserted is checked on its own.
#: Closer at the ends, where a cubic that meets a curve at a node can overshoot it
#: just before.
EXTRA_TAU = np.array([0.0, 0.02, 0.06, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 0.94,
                      0.98, 1.0])


def _slides(profile: PathProfile) -> np.ndarray:
    kinds = profile.info.get("cell_kind")
    return (np.zeros(profile.cells, bool) if kinds is None
            else np.fromiter((k[:1] == "S" for k in kinds), bool, len(kinds)))


def extra_points(profile: PathProfile, grid: SubGrid) -> tuple[np.ndarray, np.ndarray]:
    """The profile cells that are not whole grid cells (the two parts of a cell split at a
    crossing), and the slides along the MVC, with ``s`` at :data:`EXTRA_TAU` of each
    (cells, (cells * 13,)): a part can be far shorter than the spacing of the grid's
    points, and is sampled on its own; a slide meets its curve at both nodes, and can
    cross it just before (seen: 1 + 2.6e-6 at tau = 0.975 of a coarse cell, between the
    grid's last two points, whose parabola stayed under the limit)."""
    inserted = ~np.isin(profile.s, grid.s)
    cells = np.flatnonzero(inserted[1:] | inserted[:-1] | _slides(profile))
    s = (profile.s[cells, None] + EXTRA_TAU[None, :] * profile.h[cells, None]).reshape(-1)
    return cells, s


def certify(profile: PathProfile, grid: SubGrid, rows: ConstraintRows,
            constraints: PathConstraints, previous: Certificate | None = None) -> Certificate:
    """Evaluate ``profile`` against ``rows`` (at ``grid.points``) at every sub-point, and
    the cells of :func:`extra_points` at their own points (rows from ``constraints``:
    the original limits, read from its memo, which holds every ``s`` evaluated before -
    the sub-points, which 9 of a slide's 13 extra points are, and earlier rounds').

    ``previous``: the certificate of an earlier profile on a grid with the same rows at
    the same points; the grid cells whose profile cells are all unchanged (same ends,
    same cubic, bitwise) keep its results, and only the others are evaluated: a cell's
    result depends on nothing outside it, so this is the same certificate, for a
    fraction of the cost, when a round changes the profile in a few places.
    """
    N = grid.s.size - 1
    base = np.clip(np.searchsorted(grid.s, profile.s[:-1], side="right") - 1, 0, N - 1)
    key = np.column_stack([grid.s[base], grid.s[base + 1], profile.s[:-1], profile.s[1:],
                           profile.xa, profile.xb, profile.da, profile.db, _slides(profile)])
    M, R = profile.cells, rows.n_rows
    dirty = np.ones(N, bool)
    old = None
    if previous is not None and previous.cells is not None:
        prev = previous.cells
        old = np.clip(np.searchsorted(prev.key[:, 2], key[:, 2]), 0, prev.key.shape[0] - 1)
        same = (prev.key[old] == key).all(axis=1)
        dirty = np.bincount(base, weights=~same, minlength=N) > 0
    todo = np.flatnonzero(dirty[base])        # profile cells to evaluate
    res = _CellResults(key, np.zeros((M, R)), np.zeros(M), np.full(M, -np.inf),
                       np.zeros(M), np.zeros(M, int), np.full(M, -np.inf), np.zeros(M))
    if old is not None:
        keep = np.flatnonzero(~dirty[base])
        for f in ("excess", "velocity_excess", "top", "top_s", "top_row", "vtop", "vtop_s"):
            getattr(res, f)[keep] = getattr(prev, f)[old[keep]]
    if todo.size:
        _evaluate(profile, grid, rows, constraints, np.flatnonzero(dirty), todo, res)
    r, v = int(np.argmax(res.top)), int(np.argmax(res.vtop))
    if res.vtop[v] > res.top[r]:
        return Certificate(res.excess, res.velocity_excess, float(res.vtop[v]),
                           float(res.vtop_s[v]), -1, res)
    return Certificate(res.excess, res.velocity_excess, float(res.top[r]),
                       float(res.top_s[r]), int(res.top_row[r]), res)


def _evaluate(profile, grid, rows, constraints, groups, todo, res: _CellResults) -> None:
    """Fill ``res`` for the profile cells ``todo``: the sub-points of the grid cells
    ``groups`` (which hold them) and the extra points of those of them that have any
    (their rows read by index from ``constraints``' memo: each ``s`` evaluated once)."""
    m = grid.m
    b = np.repeat(groups, m + 1)
    j = np.tile(np.arange(m + 1), groups.size)
    idx = b * m + j                                  # into grid.points / rows
    s = grid.points[idx]
    k = np.searchsorted(profile.s, s, side="right") - 1
    ends = np.searchsorted(profile.s, grid.s)        # profile node index of each grid node
    k = np.where(j == 0, ends[b], np.where(j == m, ends[b + 1] - 1, k))
    k = np.clip(k, 0, profile.cells - 1)
    tau = np.clip((s - profile.s[k]) / profile.h[k], 0.0, 1.0)
    tau = np.where(j == m, 1.0, np.where(j == 0, 0.0, tau))
    res.excess[todo] = 0.0
    res.velocity_excess[todo] = 0.0
    res.top[todo] = res.vtop[todo] = -np.inf
    parts = [(rows, idx, k, tau, s, groups.size, m + 1)]
    cells, se = extra_points(profile, grid)
    n = EXTRA_TAU.size
    wanted = np.isin(cells, todo)
    cells, se = cells[wanted], se.reshape(-1, n)[wanted].reshape(-1)
    if cells.size:
        ke = np.repeat(cells, n)
        te = np.tile(EXTRA_TAU, cells.size)
        extra, at = constraints.rows_index(se)
        parts.append((extra, at, ke, te, se, cells.size, n))
    for part in parts:
        _accumulate(profile, *part, res)


def _accumulate(profile, rows, row_of, k, tau, s, groups, per_group, res) -> None:
    """Ratios at ``(k, tau)`` (``groups`` runs of ``per_group`` points, sample ``i`` reading
    ``rows`` at ``row_of[i]``), each raised to the parabola through its neighbours, into
    ``res``'s per-cell maxima (``core.h``: ``ts_certify``)."""
    xv = rows.x_velocity[:, None] if rows.x_velocity_joints is None else rows.x_velocity_joints
    arrays = [np.ascontiguousarray(k, dtype=np.int64)] + [
        np.ascontiguousarray(a, dtype=float) for a in (tau, s)] + [
        np.ascontiguousarray(row_of, dtype=np.int64)] + [
        np.ascontiguousarray(a, dtype=float) for a in (
            profile.xa, profile.xb, profile.da, profile.db, profile.h, rows.A, rows.B, rows.C,
            rows.D, rows.lo, rows.hi, xv)]
    outs = (res.excess, res.velocity_excess, res.top, res.top_s, res.top_row, res.vtop,
            res.vtop_s)
    for o in outs:
        if not (o.flags.c_contiguous and o.dtype in (np.float64, np.int64)):
            raise TypeError("certify: result arrays must be contiguous float64/int64")
    flag = library().ts_certify(groups, per_group, rows.n_rows, xv.shape[1], _PEAK_BOUND,
                                *(a.ctypes.data for a in arrays),
                                *(o.ctypes.data for o in outs))
    if flag:
        raise MemoryError("certify: the C kernel could not allocate its buffers")


#: Bound on (parabola peak - highest point) / (highest - lowest point) over a group, with
#: room: 0.125 for equally spaced points, 0.333 for :data:`EXTRA_TAU` (measured on 4e5
#: random groups each; ``tests/test_planner.py`` checks it).
_PEAK_BOUND = 0.5
