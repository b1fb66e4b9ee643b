"""The local back-off of the certification: :class:`Margins` holds a relative tightening
per constraint row (and of the velocity limit) at the grid's nodes, widens it where the
certified profile still overshoots (:meth:`Margins.widen`), and applies it to the rows the
next round plans with (:func:`_tightened`: each box shrunk, never past the row's value at
rest).  :mod:`timescale.planning.admissibility` measures the overshoot it reads.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..tolerances import (
    ARC_REACH,
    BACKOFF_CUSHION,
    BACKOFF_FACTOR,
    BACKOFF_MAX,
    BACKOFF_RAMP,
    BACKOFF_WINDOW,
)
from .admissibility import Certificate, SubGrid
from .constraints import ConstraintRows
from .profile import PathProfile


def _tightened(rows: ConstraintRows, mu: np.ndarray, mu_velocity: np.ndarray) -> ConstraintRows:
    """``rows`` with each box shrunk to ``(1 - mu) [lo, hi]`` (the coefficients scaled by
    ``1 / (1 - mu)``), but never so far that the row's value at rest (gravity, ``D``)
    falls outside: ``mu`` stops at 90 % of the room ``D`` leaves."""
    at_rest = np.maximum(rows.D / rows.hi, rows.D / rows.lo)      # |D| over its bound
    mu = np.minimum(mu, 0.9 * np.maximum(1.0 - at_rest, 0.0))
    scale = 1.0 / (1.0 - mu)
    return replace(rows, A=rows.A * scale, B=rows.B * scale, C=rows.C * scale,
                   D=rows.D * scale, x_velocity=rows.x_velocity * (1.0 - mu_velocity) ** 2)


def _arc_ends(profile: PathProfile) -> tuple[np.ndarray, np.ndarray]:
    """Per profile cell (M,), ``s`` where the arc it lies on begins (a backward arc: the
    first of its run of backward cells) and ends (a forward arc: the last of its run of
    forward cells); the cell's own ends elsewhere."""
    kinds = np.asarray(profile.info.get("cell_kind", [""] * profile.cells), dtype=str)
    fwd, bwd = np.char.startswith(kinds, "F"), np.char.startswith(kinds, "B")
    k = np.arange(profile.cells)
    # the last forward cell of each run: the next index that is not forward, less one
    stop = np.where(~fwd, k, profile.cells)
    stop = np.minimum.accumulate(stop[::-1])[::-1]
    last = profile.s[np.where(fwd, stop, k + 1)]
    start = np.where(~bwd, k, -1)
    start = np.maximum.accumulate(start)
    first = profile.s[np.where(bwd, start + 1, k)]
    return first, last


class Margins:
    """Relative tightening ``mu`` per row (and of the velocity limit), at the grid nodes,
    linear in between (at the sub-grid points the sweeps read).

    ``mu = 0`` everywhere to start; :meth:`widen` raises it to
    :data:`~timescale.tolerances.BACKOFF_FACTOR` times a cell's excess over the cell and
    :data:`~timescale.tolerances.BACKOFF_WINDOW` cells either side.
    """

    def __init__(self, grid: SubGrid, n_rows: int, spacing: float | None = None) -> None:
        self.grid = grid
        self.spacing = float(np.diff(grid.s).max()) if spacing is None else spacing
        self.mu = np.zeros((grid.s.size, n_rows))
        self.mu_velocity = np.zeros(grid.s.size)
        self.rounds = 0
        self._last = np.full(grid.s.size - 1, np.inf)  # last round's torque excess per cell

    @property
    def active(self) -> bool:
        return bool(self.mu.any() or self.mu_velocity.any())

    def _at_points(self, mu: np.ndarray, m: int) -> np.ndarray:
        frac = (np.arange(m) / m)[:, None]
        inner = ((1 - frac)[None] * mu[:-1, None] + frac[None] * mu[1:, None])
        return np.concatenate([inner.reshape(-1, mu.shape[1]), mu[-1:]])

    def apply(self, rows: ConstraintRows, m: int | None = None) -> ConstraintRows:
        """``rows`` at the sub-grid points (or at ``m`` points per cell of the same grid,
        e.g. :meth:`SubGrid.halves`) with the margins applied."""
        if not self.active:
            return rows
        m = self.grid.m if m is None else m
        return _tightened(rows, self._at_points(self.mu, m),
                          self._at_points(self.mu_velocity[:, None], m)[:, 0])

    def _per_grid_cell(self, profile: PathProfile, values: np.ndarray) -> np.ndarray:
        N = self.grid.s.size - 1
        base = np.clip(np.searchsorted(self.grid.s, profile.s[:-1], side="right") - 1, 0, N - 1)
        out = np.zeros((N,) + values.shape[1:])
        np.maximum.at(out, base, values)
        return out

    @property
    def last_excess(self) -> np.ndarray:
        """Per grid cell (N,), the largest row excess the last back-off round saw (inf
        before any)."""
        return self._last

    def worst_excess(self, profile: PathProfile, cert: Certificate) -> np.ndarray:
        """Per grid cell (N,), the largest excess of any profile cell in it, any limit."""
        worst = np.maximum(cert.excess.max(axis=1, initial=0.0), cert.velocity_excess)
        return self._per_grid_cell(profile, worst)

    def cost(self, profile: PathProfile, cert: Certificate, rows: ConstraintRows
             ) -> np.ndarray:
        """Per grid cell (N,), the estimated relative time cost of backing it off as
        :meth:`widen` would: the time the profile spends within the margin's reach of the
        cell, over the traversal time, times the slowdown there - half the relative
        tightening of the row's room beside its value at rest (a row that gravity already
        uses to a fraction ``rho`` of its bound loses ``mu / (1 - rho)`` of its room), the
        whole tightening for the velocity limit.  ``rows``: the original rows at the grid
        nodes.  An estimate (the slowdown reaches somewhat beyond the window), for choosing
        between backing off and refining, not a measurement."""
        at_rest = np.maximum(rows.D / rows.hi, rows.D / rows.lo)            # (N + 1, R)
        room = np.maximum(1.0 - np.maximum(at_rest[:-1], at_rest[1:]), 1e-12)
        row_excess = self._per_grid_cell(profile, cert.excess)              # (N, R)
        slow = np.where(row_excess > 0, 0.5 * (BACKOFF_FACTOR * row_excess + BACKOFF_CUSHION)
                        / room, 0.0).max(axis=1, initial=0.0)
        slow = np.maximum(slow, BACKOFF_FACTOR * self._per_grid_cell(profile,
                                                                     cert.velocity_excess))
        reach = (BACKOFF_WINDOW + 0.5 * BACKOFF_RAMP) * self.spacing
        s = self.grid.s
        # (a forward arc lowered in one cell stays lower down to its end, a backward arc
        # back to its start: the slowdown reaches that far along the arc)
        first, last = _arc_ends(profile)
        N = s.size - 1
        lo, hi = np.full(N, np.inf), np.full(N, -np.inf)
        base = np.clip(np.searchsorted(s, profile.s[:-1], side="right") - 1, 0, N - 1)
        np.minimum.at(lo, base, np.maximum(first, profile.s[:-1] - ARC_REACH * self.spacing))
        np.maximum.at(hi, base, np.minimum(last, profile.s[1:] + ARC_REACH * self.spacing))
        t = np.interp([np.minimum(s[:-1] - reach, lo), np.maximum(s[1:] + reach, hi)],
                      profile.s, profile.t)
        return slow * (t[1] - t[0]) / max(profile.traversal_time, 1e-300)

    def remapped(self, grid: SubGrid) -> Margins:
        """The margins on a refined grid (linear in ``s`` between the old nodes)."""
        out = Margins(grid, self.mu.shape[1], self.spacing)
        out.mu = np.column_stack([np.interp(grid.s, self.grid.s, m) for m in self.mu.T])
        out.mu_velocity = np.interp(grid.s, self.grid.s, self.mu_velocity)
        old = np.clip(np.searchsorted(self.grid.s, grid.s[:-1], side="right") - 1, 0,
                      self.grid.s.size - 2)
        out._last = self._last[old]
        out.rounds = self.rounds
        return out

    def apply_at(self, rows: ConstraintRows) -> ConstraintRows:
        """``rows`` at any ``s`` (``rows.s``) with the margins there (linear in ``s``
        between the grid nodes, as at the sub-grid points)."""
        if not self.active:
            return rows
        mu = np.column_stack([np.interp(rows.s, self.grid.s, m) for m in self.mu.T])
        return _tightened(rows, mu, np.interp(rows.s, self.grid.s, self.mu_velocity))

    def widen(self, profile: PathProfile, cert: Certificate, tol: float,
              skip: np.ndarray | None = None) -> None:
        """Tighten around every profile cell whose excess is above ``tol`` (except in the
        grid cells ``skip``).

        A grid cell's margin rises to ``BACKOFF_FACTOR`` times its excess (on top of what
        it has), flat over the cell and :data:`~timescale.tolerances.BACKOFF_WINDOW` first
        cell widths either side, then falls to 0 along half a cosine over
        :data:`~timescale.tolerances.BACKOFF_RAMP` more: a margin that stopped abruptly
        (or bent sharply) would put a kink into the bound the sweeps follow, which the
        next cell's cubic could not follow either.
        """
        N = self.grid.s.size - 1
        base = np.searchsorted(self.grid.s, profile.s[:-1], side="right") - 1
        base = np.clip(base, 0, N - 1)
        # On a slide along the velocity limit the profile is that curve, whatever the
        # torque rows' margins: a torque excess there that the torque margin of the
        # last round did not shrink (by half) lowers the curve itself.
        on_curve = np.asarray(profile.info.get("on_velocity_limit", np.zeros(profile.cells, bool)))
        torque = cert.excess.max(axis=1, initial=0.0)
        stuck = on_curve & (torque > tol) & (torque > 0.5 * self._last[base])
        self._last = np.zeros(N)
        np.maximum.at(self._last, base, torque)
        velocity = np.maximum(cert.velocity_excess, np.where(stuck, torque, 0.0))
        excess = np.column_stack([cert.excess, velocity])
        # (plus a cushion on the rows: the margin's own slope makes new errors of about a
        # hundredth of it, which would otherwise take another round each; none on the
        # velocity limit, whose slides follow the curve exactly)
        cushion = np.r_[np.full(cert.excess.shape[1], BACKOFF_CUSHION), 0.0]
        excess = np.where(excess > tol, excess + cushion, 0.0)
        per_cell = np.zeros((N, excess.shape[1]))
        np.maximum.at(per_cell, base, excess)
        if skip is not None:
            per_cell[skip] = 0.0  # these cells are refined instead
        # spread to the nodes within reach, measured in the planner's first cell width
        # (``spacing``): over refined cells a reach counted in cells would be so short
        # that the margin's own slope would dominate the bound
        s = self.grid.s
        add = np.zeros((N + 1, excess.shape[1]))
        flat, ramp = BACKOFF_WINDOW * self.spacing, (BACKOFF_RAMP + 1) * self.spacing
        cells = np.flatnonzero(per_cell.max(axis=1) > 0)
        if cells.size:  # every (cell, node within its reach) pair at once
            lo = np.searchsorted(s, s[cells] - flat - ramp)
            hi = np.searchsorted(s, s[cells + 1] + flat + ramp, side="right")
            counts = hi - lo
            b = np.repeat(cells, counts)
            node = np.repeat(lo, counts) + (np.arange(counts.sum())
                                            - np.repeat(np.cumsum(counts) - counts, counts))
            out = np.maximum(np.maximum((s[b] - flat) - s[node], s[node] - (s[b + 1] + flat)),
                             0)
            weight = 0.5 * (1.0 + np.cos(np.pi * np.minimum(out / ramp, 1.0)))
            np.maximum.at(add, node, weight[:, None] * per_cell[b])
        self.mu = np.minimum(self.mu + BACKOFF_FACTOR * add[:, :-1], BACKOFF_MAX)
        self.mu_velocity = np.minimum(self.mu_velocity + BACKOFF_FACTOR * add[:, -1],
                                      BACKOFF_MAX)
        self.rounds += 1

    def report(self) -> dict:
        """JSON-safe summary: rounds, grid cells backed off, largest margin."""
        touched = (self.mu.max(axis=1) > 0) | (self.mu_velocity > 0)
        cells = touched[:-1] | touched[1:]
        return {"rounds": self.rounds, "cells": int(cells.sum()),
                "max_margin": float(max(self.mu.max(initial=0.0),
                                        self.mu_velocity.max(initial=0.0)))}
