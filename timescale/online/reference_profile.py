"""The nominal velocity profile as the on-line loop reads it: the plan's own cells.

The secondary loop needs ``s'_n(s)`` and ``s''_n(s)`` at any ``s`` (Algorithms
1 and 2, and nominal execution).  :class:`ReferenceProfile` holds the planned
:class:`~timescale.planning.profile.PathProfile` itself, not a resampled table, and
evaluates its cubic cells exactly, twice on purpose: in numpy (the plain-Python
reference run) and as a CasADi function with the cells as constants (the closed-loop
step reads them as data instead, :class:`~timescale.simulation.loop_data.ProfileData`).

The CasADi form finds the cell in O(log M): a binary-search linear interpolant
over the cell boundaries returns ``k + tau`` (cell index plus position in it),
and a second one over the integers ``0..M`` returns cell ``k``'s four Hermite
values exactly (at an integer the interpolation weight is exactly 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import TimescaleError
from ..planning.profile import PathProfile, hermite
from ..planning.trajectory import NominalTrajectory


@dataclass(frozen=True)
class ReferenceProfile:
    """A velocity profile for the on-line loop.

    ``profile``: the cells (a plan's, or a hand-made one); ``timed``: whether it is a
    planned trajectory with a time law, which nominal execution follows.
    """

    profile: PathProfile
    timed: bool = True

    @property
    def s0(self) -> float:
        return self.profile.s0

    @property
    def sf(self) -> float:
        return self.profile.sf

    @property
    def duration(self) -> float | None:
        return self.profile.traversal_time if self.timed else None

    @classmethod
    def from_trajectory(cls, traj: NominalTrajectory) -> ReferenceProfile:
        """The profile of a planned (or loaded ``.npz``) trajectory."""
        if traj.profile is None:
            raise TimescaleError("this trajectory was loaded from a CSV table, which holds no "
                                 "profile: load the .npz file to execute it")
        return cls(traj.profile, True)

    @classmethod
    def piecewise_linear(cls, knots_s, knots_sdot) -> ReferenceProfile:
        """A hand-made profile (:meth:`PathProfile.piecewise_linear`), without a time law."""
        return cls(PathProfile.piecewise_linear(knots_s, knots_sdot), False)

    # -- evaluation -----------------------------------------------------------
    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``s'_n(s), s''_n(s)`` (``s`` clipped to the profile)."""
        x, dx = self.profile.x(s)
        return np.sqrt(x), 0.5 * dx

    def law(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nominal time law ``s_n(t), s'_n(t), s''_n(t)`` (``t`` clipped)."""
        if not self.timed:
            raise TimescaleError("this profile has no time law: nominal execution needs a "
                                 "planned trajectory")
        return self.profile.state_at_time(t)

    @cached_property
    def function(self) -> ca.Function:
        """CasADi ``profile_n(s) -> (s'_n, s''_n)``, the cells evaluated exactly (see the
        module docstring); ``s`` is clipped to ``[s0, sf]``."""
        prof = self.profile
        M = prof.cells
        opts = {"lookup_mode": ["binary"]}
        position = ca.interpolant("cell_position", "linear", [prof.s],
                                  np.arange(M + 1, dtype=float), opts)
        data = np.column_stack([prof.xa, prof.xb, prof.da, prof.db, prof.h, prof.s[:-1]])
        data = np.vstack([data, data[-1:]])  # row M: so that cell M - 1 is read at weight 0
        cell = ca.interpolant("cell_data", "linear", [np.arange(M + 1, dtype=float)],
                              data.ravel(), opts)
        s = ca.SX.sym("s")
        sc = ca.fmin(ca.fmax(s, prof.s0), prof.sf)
        pos = position(sc)
        k = ca.fmin(ca.floor(pos), M - 1)
        xa, xb, da, db, h, start = ca.vertsplit(cell(k))
        x, dx = hermite(xa, xb, da, db, h, ca.fmin(ca.fmax((sc - start) / h, 0), 1))
        return ca.Function("profile_n", [s], [ca.sqrt(ca.fmax(x, 0)), 0.5 * dx], ["s"],
                           ["sdot_n", "sddot_n"])
