"""The nominal velocity profile as the on-line loop reads it.

The secondary loop needs ``s'_n(s)`` and ``s''_n(s)`` at any ``s`` (Algorithms
1 and 2), and nominal execution needs the time law ``s_n(t), s'_n(t),
s''_n(t)``.  :class:`ReferenceProfile` holds both as dense tables with linear
interpolation, available as CasADi interpolants (compiled into the
closed-loop step) and as ``numpy.interp`` (the plain-Python reference run):
the two compute the same formula.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .errors import TimescaleError
from .trajectory import NominalTrajectory

#: Width (in s) of the ramp that stands for a jump in a piecewise profile.
JUMP_WIDTH = 1e-6


@dataclass(frozen=True)
class ReferenceProfile:
    """Tables of the nominal profile.

    ``s, sdot, sddot``: ``s'_n(s)`` and ``s''_n(s)`` at increasing ``s``;
    ``t, ts, tsdot, tsddot``: the time law at increasing ``t`` (None if the
    profile has none, e.g. a hand-made profile that is never executed nominally).
    """

    s: np.ndarray
    sdot: np.ndarray
    sddot: np.ndarray
    t: np.ndarray | None = None
    ts: np.ndarray | None = None
    tsdot: np.ndarray | None = None
    tsddot: np.ndarray | None = None

    @property
    def s0(self) -> float:
        return float(self.s[0])

    @property
    def sf(self) -> float:
        return float(self.s[-1])

    @property
    def duration(self) -> float | None:
        return None if self.t is None else float(self.t[-1])

    @classmethod
    def from_trajectory(cls, traj: NominalTrajectory, points: int = 8001,
                        dt: float = 5e-4) -> ReferenceProfile:
        """Tables from a planned trajectory: ``points`` values of ``s``, and the time law
        every ``dt`` seconds."""
        prof = traj.profile
        s0, sf = (prof.s0, prof.sf) if prof is not None else (traj.table[0, 1],
                                                             traj.table[-1, 1])
        s = np.linspace(s0, sf, points)
        sd, sdd = traj.velocity_profile(s)
        t = np.arange(0.0, traj.duration, dt)
        t = np.append(t, traj.duration)
        ts, tsd, tsdd = traj.path_state(t)
        return cls(s, sd, sdd, t, ts, tsd, tsdd)

    @classmethod
    def piecewise_linear(cls, knots_s, knots_sdot) -> ReferenceProfile:
        """A hand-made profile through ``(s_j, s'_j)`` knots, linear between them.

        Equal consecutive ``s_j`` make a jump (a ramp of :data:`JUMP_WIDTH`).  The
        path acceleration is ``s''_n = s'_n d s'_n / ds`` on the linear pieces and
        0 at the jumps (the paper, Figure 2: "let the saturation do the work").
        """
        s = np.asarray(knots_s, dtype=float)
        v = np.asarray(knots_sdot, dtype=float)
        if s.ndim != 1 or s.shape != v.shape or s.size < 2:
            raise TimescaleError("a piecewise profile needs lists s and sdot of equal length >= 2")
        if np.any(np.diff(s) < 0) or np.any(v < 0) or not np.all(np.isfinite(np.r_[s, v])):
            raise TimescaleError(f"piecewise profile: s must be non-decreasing and sdot >= 0, "
                                 f"got s = {s.tolist()}, sdot = {v.tolist()}")
        out_s, out_v, out_a = [], [], []
        for j in range(s.size - 1):
            a, b = s[j], s[j + 1]
            jump = b - a <= 0
            if jump:
                continue
            slope = (v[j + 1] - v[j]) / (b - a)
            start = a + (JUMP_WIDTH if j > 0 and s[j - 1] == a else 0.0)
            grid = np.linspace(start, b, max(2, int(np.ceil((b - start) / 1e-3)) + 1))
            val = v[j] + slope * (grid - a)
            out_s.append(grid)
            out_v.append(val)
            out_a.append(val * slope)
        s_all = np.concatenate(out_s)
        keep = np.concatenate([[True], np.diff(s_all) > 0])
        return cls(s_all[keep], np.concatenate(out_v)[keep], np.concatenate(out_a)[keep])

    # -- evaluation -----------------------------------------------------------
    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``s'_n(s), s''_n(s)`` by linear interpolation (``s`` clipped to the table)."""
        s = np.clip(s, self.s0, self.sf)
        return np.interp(s, self.s, self.sdot), np.interp(s, self.s, self.sddot)

    def law(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s_n(t), s'_n(t), s''_n(t)`` by linear interpolation (``t`` clipped)."""
        if self.t is None:
            raise TimescaleError("this profile has no time law: nominal execution needs a "
                                 "planned trajectory")
        t = np.clip(t, 0.0, self.duration)
        return (np.interp(t, self.t, self.ts), np.interp(t, self.t, self.tsdot),
                np.interp(t, self.t, self.tsddot))

    @cached_property
    def interpolants(self) -> dict[str, ca.Function]:
        """CasADi 'linear' interpolants: ``sdot_n(s)``, ``sddot_n(s)`` and, when there is a
        time law, ``s_n(t)``, ``sdot_n(t)``, ``sddot_n(t)``."""
        # binary search: the default lookup scans the table linearly (O(K) per call)
        opts = {"lookup_mode": ["binary"]}

        def make(name, grid, values):
            return ca.interpolant(name, "linear", [grid], values, opts)

        out = {"sdot": make("sdot_n", self.s, self.sdot),
               "sddot": make("sddot_n", self.s, self.sddot)}
        if self.t is not None:
            out["law_s"] = make("s_n", self.t, self.ts)
            out["law_sdot"] = make("sdot_law", self.t, self.tsdot)
            out["law_sddot"] = make("sddot_law", self.t, self.tsddot)
        return out
