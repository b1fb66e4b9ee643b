"""The planned velocity profile ``s'(s)`` and its time law.

A :class:`PathProfile` is piecewise cubic in ``x = s'^2`` over cells
``[s_k, s_{k+1}]``: each cell holds ``x`` and ``dx/ds = 2 s''`` at both ends
(cubic Hermite), so ``s''`` is continuous inside a cell and may jump between
cells (a bang-bang switch).  Time follows from ``dt = ds / s'``, integrated per
cell with a substitution that removes the ``1/sqrt(x)`` singularity where the
path starts or stops at rest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Gauss-Legendre nodes and weights on [0, 1], 5 points (per half cell, after the
#: substitution that removes the 1/sqrt singularity: exact for degree 9).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


@dataclass(frozen=True)
class SwitchPoint:
    """Where the profile touches the admissible-region boundary.

    ``kind``: ``"tangent"`` (smooth MVC), ``"singular"`` (a zero-inertia point,
    some ``a1_i(s) = 0``), ``"discontinuity"`` (a path breakpoint),
    ``"velocity"`` (on the joint-velocity limit curve).
    """

    s: float
    sdot: float
    kind: str

    def as_dict(self) -> dict[str, Any]:
        return {"s": float(self.s), "sdot": float(self.sdot), "kind": self.kind}


def hermite(xa, xb, da, db, h, tau):
    """Cubic Hermite value and ``d/ds`` on a cell of width ``h`` at ``tau in [0, 1]``."""
    t2, t3 = tau * tau, tau * tau * tau
    value = ((2 * t3 - 3 * t2 + 1) * xa + (t3 - 2 * t2 + tau) * h * da
             + (-2 * t3 + 3 * t2) * xb + (t3 - t2) * h * db)
    slope = ((6 * t2 - 6 * tau) * xa + (3 * t2 - 4 * tau + 1) * h * da
             + (-6 * t2 + 6 * tau) * xb + (3 * t2 - 2 * tau) * h * db) / h
    return value, slope


def _substitution_nodes(t0, t1):
    """Quadrature on ``tau in [t0, t1]`` for integrands ~ 1/sqrt(tau - end) at either end.

    The interval is split at its middle and each half mapped by ``tau = end -+
    (half) w^2``, which makes the integrand smooth where ``x`` vanishes at an end.
    Returns ``tau`` (..., 10) and weights (..., 10) such that the integral of
    ``g`` is ``sum(weights * g(tau))``.
    """
    t0, t1 = np.asarray(t0, float)[..., None], np.asarray(t1, float)[..., None]
    half = 0.5 * (t1 - t0)
    taus, weights = [], []
    for end, sign in ((t0, 1.0), (t1, -1.0)):
        taus.append(end + sign * half * _GL_X**2)
        weights.append(_GL_W * 2.0 * half * _GL_X + 0 * end)
    return np.concatenate(taus, axis=-1), np.concatenate(weights, axis=-1)


@dataclass
class PathProfile:
    """A velocity profile along the path and how it was found.

    Attributes:
        s: cell boundaries (M+1,).
        xa, xb, da, db: per cell (M,): ``s'^2`` and ``d(s'^2)/ds`` at its two ends.
        method: ``"phase-plane"`` or ``"collocation"``.
        grid: the planner's number of cells.
        switch_points: where the profile touches the boundary of the admissible region.
        mvc_s, mvc_x: the maximum velocity curve ``s'^2`` on the planner's grid.
        binding: per node of ``s``, the label of the limit closest to active.
        info: anything else the planner reports (solve time, tightening, ...).
        velocity_curve: optional ``s -> (x_velocity, d x_velocity / ds)``, the
            joint-velocity limit on ``s'^2``; the profile is kept under it at every ``s``.
        near_velocity: optional, per cell: whether the cell comes close enough to the
            velocity-limit curve for ``velocity_curve`` to matter (others skip it).
        mvc_limit, near_mvc: optional ``s -> x_mvc(s)`` and, per cell, whether to apply it:
            next to a zero-inertia point the MVC has a corner that a cubic cell can
            cut; there ``s'^2`` is kept under the exact MVC too (the time law skips
            this clip: the excursions are ~1e-6 of ``s'^2`` over parts of a few cells).
        sddot_limits: optional ``(s, x) -> (u_min, u_max)``, the exact bounds on
            ``s''``.  With it, ``s''`` is kept inside its bounds at every ``s``,
            not only at the nodes: on a forward arc the
            interpolated ``s''`` is replaced by the exact extremal ``u_max``
            where it would exceed it (bang-bang is exactly that), on a backward
            arc by ``u_min``.  ``info["max_consistency_error"]`` reports how far
            ``s''`` then departs from ``(1/2) d(s'^2)/ds``.
    """

    s: np.ndarray
    xa: np.ndarray
    xb: np.ndarray
    da: np.ndarray
    db: np.ndarray
    method: str
    grid: int
    switch_points: list[SwitchPoint] = field(default_factory=list)
    mvc_s: np.ndarray | None = None
    mvc_x: np.ndarray | None = None
    binding: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    velocity_curve: Callable | None = None
    sddot_limits: Callable | None = None
    near_velocity: np.ndarray | None = None
    mvc_limit: Callable | None = None
    near_mvc: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.h = np.diff(self.s)
        cells = np.arange(self.h.size)
        self.t = np.concatenate([[0.0], np.cumsum(self._cell_time(cells, 0.0, 1.0))])

    def _cell_time(self, k: np.ndarray, t0, t1) -> np.ndarray:
        """Time (s) to cross ``tau in [t0, t1]`` of cells ``k``: ``integral h dtau / s'``."""
        tau, w = _substitution_nodes(np.broadcast_to(t0, k.shape), np.broadcast_to(t1, k.shape))
        s = self.s[k][:, None] + tau * self.h[k][:, None]
        x = self.state(s.reshape(-1), with_sddot=False)[0].reshape(s.shape)
        return np.sum(w * self.h[k][:, None] / np.sqrt(np.maximum(x, 1e-300)), axis=-1)

    @property
    def traversal_time(self) -> float:
        """Time to go from ``s0`` to ``sf`` (s)."""
        return float(self.t[-1])

    @property
    def s0(self) -> float:
        return float(self.s[0])

    @property
    def sf(self) -> float:
        return float(self.s[-1])

    def _locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(np.asarray(s, dtype=float), self.s[0], self.s[-1])
        k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.h.size - 1)
        return k, (s - self.s[k]) / self.h[k]

    def cubic(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The cells' cubic ``s'^2`` and its ``d/ds`` at ``s`` (before any limit)."""
        k, tau = self._locate(s)
        x, dx = hermite(self.xa[k], self.xb[k], self.da[k], self.db[k], self.h[k], tau)
        return np.maximum(x, 0.0), dx

    def state(self, s: np.ndarray, with_sddot: bool = True):
        """``s'^2``, ``s''`` and ``(1/2) d(s'^2)/ds`` at ``s`` (1-D array), limits applied.

        With ``with_sddot=False`` only ``s'^2`` is computed (for the time law).
        """
        s = np.asarray(s, dtype=float).reshape(-1)
        x, dx = self.cubic(s)
        if with_sddot and self.mvc_limit is not None and self.near_mvc is not None:
            sel = np.flatnonzero(self.near_mvc[self._locate(s)[0]])
            if sel.size:
                x[sel] = np.minimum(x[sel], np.maximum(self.mvc_limit(s[sel]), 0.0))
        if self.velocity_curve is not None:
            if self.near_velocity is None:
                sel = np.arange(s.size)
            else:
                sel = np.flatnonzero(self.near_velocity[self._locate(s)[0]])
            if sel.size:
                x_vel, dx_vel = self.velocity_curve(s[sel])
                over = x[sel] > x_vel
                x[sel] = np.where(over, x_vel, x[sel])
                dx[sel] = np.where(over, dx_vel, dx[sel])
        if not with_sddot:
            return x, None, None
        u = 0.5 * dx
        if self.sddot_limits is not None:
            umin, umax = self.sddot_limits(s, x)
            u = np.minimum(np.maximum(u, umin), np.maximum(umax, umin))
        return x, u, 0.5 * dx

    def x(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``s'^2`` and ``2 s''`` at ``s`` (shape of ``s``)."""
        shape = np.shape(s)
        x, u, _ = self.state(s)
        return x.reshape(shape), (2 * u).reshape(shape)

    def sdot(self, s: np.ndarray) -> np.ndarray:
        """Path speed ``s'(s)`` (1/s)."""
        return np.sqrt(self.x(s)[0])

    def sddot(self, s: np.ndarray) -> np.ndarray:
        """Path acceleration ``s''(s)`` (1/s^2)."""
        return 0.5 * self.x(s)[1]

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Time ``t(s)`` at which the profile reaches ``s`` (s)."""
        shape = np.shape(s)
        k, tau = self._locate(np.reshape(s, -1))
        return (self.t[k] + self._cell_time(k, 0.0, tau)).reshape(shape)

    def time_table(self, per_cell: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, s, s')`` at ``per_cell`` sub-nodes of every cell, for inverting ``t(s)``."""
        tau = np.linspace(0.0, 1.0, per_cell + 1)[:-1]
        k = np.repeat(np.arange(self.h.size), per_cell)
        tt = np.tile(tau, self.h.size)
        part = self._cell_time(k, 0.0, tt)
        t = np.concatenate([self.t[k] + part, [self.t[-1]]])
        s = np.concatenate([self.s[k] + tt * self.h[k], [self.s[-1]]])
        return t, s, self.sdot(s)
