"""The plan as data for the generated closed-loop step: the path's spline and the profile's
cells, packed into one parameter vector and evaluated inside the step by lookup.

A compiled step then depends only on the robot, the plant, the controller and loop
kinds, the mode and the step size - not on the path or the profile - so executing a
new plan of the same robot compiles nothing.  Each table is padded to a capacity (a
power of two, at least :data:`MIN_CELLS`), the one thing the generated code fixes;
padding knots lie beyond ``sf`` and are never read (``s`` is clipped to the path).

The lookup is CasADi's linear interpolant with the grid and the values as inputs
(read in place by the generated code, not copied): over the knots, by binary search,
it returns ``k + tau`` (segment index and position in it); over the integers
``0..K``, an equidistant grid it indexes directly (``lookup_mode`` ``exact``, no
search), it returns segment ``k``'s coefficients exactly (at an integer the
interpolation weight is exactly 0).  The step evaluates the same
cubic pieces as :class:`~timescale.path.paths.JointPath` (Horner) and
:class:`~timescale.planning.profile.PathProfile` (Hermite); the plain-Python twin of the loop
evaluates those classes themselves, in numpy, so a test comparing the two compares
the lookup with the plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..path.paths import JointPath
from ..path.spline import piece
from ..planning.profile import PathProfile, hermite

#: Smallest capacity of a packed table (segments or cells).
MIN_CELLS = 8
_SEARCH = {"lookup_mode": ["binary"]}
#: the integers 0..K are equidistant: cell k is found by ``(x - 0) K / K``, exact for an
#: integer x (the same cell the binary search finds, without its ~log2 K branches)
_INDEX = {"lookup_mode": ["exact"]}


def capacity(cells: int, minimum: int = MIN_CELLS) -> int:
    """The power of two >= ``cells`` (and >= ``minimum``) a table is padded to."""
    return max(minimum, 1 << int(np.ceil(np.log2(max(cells, 1)))))


def _padded_grid(nodes: np.ndarray, cap: int) -> np.ndarray:
    """``nodes`` (M+1,) continued to ``cap + 1`` strictly increasing values past the end."""
    extra = cap + 1 - nodes.size
    span = max(float(nodes[-1] - nodes[0]), 1.0)
    return np.concatenate([nodes, nodes[-1] + span * np.arange(1, extra + 1)])


def _padded_rows(rows: np.ndarray, cap: int) -> np.ndarray:
    """``rows`` (M, w) continued to ``cap + 1`` rows by repeating the last (row ``cap``
    lets cell ``cap - 1`` be read at interpolation weight 0)."""
    return np.vstack([rows, np.repeat(rows[-1:], cap + 1 - rows.shape[0], axis=0)])


def _lookup(s, grid, ints, values, count: int, width: int, cells):
    """SX: index ``k`` of the cell of ``s`` (``cells`` real ones, a symbol) in ``grid`` and
    its ``width`` values; ``ints`` is ``0, 1, ..., count`` (data too: as constants they
    would be written out at every call site of the generated code)."""
    position = ca.interpolant("position", "linear", [count + 1], 1, _SEARCH)
    table = ca.interpolant("table", "linear", [count + 1], width, _INDEX)
    k = ca.fmin(ca.floor(position(s, grid, ints)), cells - 1)
    return k, table(k, ints, ca.vec(values.T))


@dataclass(frozen=True)
class SplineData:
    """A cubic spline path as a table: ``knots`` (K+1,), ``coef`` (K, 4, n) with
    ``f(s) = c0 + c1 h + c2 h^2 + c3 h^3``, ``h = s - knot_k`` (:mod:`timescale.path.spline`)."""

    knots: np.ndarray
    coef: np.ndarray

    @property
    def segments(self) -> int:
        return self.coef.shape[0]

    def pack(self, cap: int) -> np.ndarray:
        """(cap + 1) knots, the integers 0..cap, (cap + 1) x (1 + 4n) segment rows (its
        knot, then its four coefficient vectors), and the number of segments."""
        n = self.coef.shape[2]
        rows = np.column_stack([self.knots[:-1], self.coef.reshape(self.segments, 4 * n)])
        return np.concatenate([_padded_grid(self.knots, cap), np.arange(cap + 1.0),
                               _padded_rows(rows, cap).ravel(), [float(self.segments)]])

    @staticmethod
    def size(cap: int, n: int) -> int:
        return (cap + 1) * (3 + 4 * n) + 1

    @staticmethod
    def sx(s, data, cap: int, n: int) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``f, f', f''`` (n,) at ``s`` (already in the path's interval) from packed data."""
        w = 1 + 4 * n
        grid, ints = data[:cap + 1], data[cap + 1:2 * (cap + 1)]
        values = ca.reshape(data[2 * (cap + 1):(cap + 1) * (2 + w)], w, cap + 1).T
        _, row = _lookup(s, grid, ints, values, cap, w, data[-1])
        return piece(*(row[1 + j * n:1 + (j + 1) * n] for j in range(4)), s - row[0])


@dataclass(frozen=True)
class ProfileData:
    """A :class:`~timescale.planning.profile.PathProfile` as a table of its cubic Hermite cells."""

    profile: PathProfile

    def pack(self, cap: int) -> np.ndarray:
        """(cap + 1) nodes, the integers 0..cap, (cap + 1) x 6 cell values (xa, xb, da,
        db, h, start), and the number of cells."""
        p = self.profile
        rows = np.column_stack([p.xa, p.xb, p.da, p.db, p.h, p.s[:-1]])
        return np.concatenate([_padded_grid(p.s, cap), np.arange(cap + 1.0),
                               _padded_rows(rows, cap).ravel(), [float(p.cells)]])

    @staticmethod
    def size(cap: int) -> int:
        return (cap + 1) * 8 + 1

    @staticmethod
    def sx(s, data, cap: int) -> tuple[ca.SX, ca.SX]:
        """``s'_n, s''_n`` at ``s`` (already in the profile's interval) from packed data."""
        grid, ints = data[:cap + 1], data[cap + 1:2 * (cap + 1)]
        values = ca.reshape(data[2 * (cap + 1):(cap + 1) * 8], 6, cap + 1).T
        _, row = _lookup(s, grid, ints, values, cap, 6, data[-1])
        xa, xb, da, db, h, start = ca.vertsplit(row)
        x, dx = hermite(xa, xb, da, db, h, ca.fmin(ca.fmax((s - start) / h, 0), 1))
        return ca.sqrt(ca.fmax(x, 0)), 0.5 * dx


def spline_of(path: JointPath) -> SplineData | None:
    """The spline table of a spline path (None for an analytic path, which the step
    keeps symbolic)."""
    spline = getattr(path, "spline", None)
    return None if spline is None else SplineData(*spline)
