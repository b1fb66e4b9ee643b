"""Minimum-time direct collocation in the path domain (CasADi + IPOPT): the cross-check.

Unknowns on a grid ``s_0 < ... < s_N``: the path speed ``c_k = s'(s_k)`` at the
nodes (``b_k = c_k^2``, the form of Rockit's transformed path-following
examples, with friction entering exactly as ``C c``) and a constant path
acceleration ``a_k`` per cell, so that ``b_{k+1} = b_k + 2 a_k (s_{k+1} - s_k)``.
Every constraint row holds at both ends of every cell.  The traversal time is

    T = sum_k 2 (s_{k+1} - s_k) / (c_k + c_{k+1})    (exact for constant a_k).

The solver is warm-started from a profile (normally the phase-plane one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import SolverError, TimescaleError
from .constraints import PathConstraints
from .profile import PathProfile


def plan_collocation(constraints: PathConstraints, grid: int = 400,
                     warm_start: PathProfile | None = None, tol: float = 1e-10,
                     max_iter: int = 3000) -> PathProfile:
    """Solve the minimum-time problem by direct collocation on ``grid`` cells.

    Args:
        constraints: robot, path and limits.
        grid: number of cells (uniform in ``s``).
        warm_start: a profile to start IPOPT from (e.g. the phase-plane result).
        tol: IPOPT's tolerance.

    Raises:
        TimescaleError: IPOPT did not converge (the message gives its status).
    """
    if not (isinstance(grid, (int, np.integer)) and grid >= 4):
        raise TimescaleError(f"grid {grid!r}: expected an integer >= 4")
    t0 = time.perf_counter()
    path = constraints.dynamics.path
    s = path.grid(int(grid) + 1)
    h = np.diff(s)
    rows = constraints.rows(s)
    N, R = h.size, rows.n_rows
    c = ca.SX.sym("c", N + 1)
    a = ca.SX.sym("a", N)
    g, lbg, ubg = [], [], []
    g.append(c[1:] ** 2 - c[:-1] ** 2 - 2 * ca.DM(h) * a)
    lbg.append(np.zeros(N))
    ubg.append(np.zeros(N))
    for end in (slice(0, N), slice(1, N + 1)):
        for r in range(R):
            cc = c[end] if end.start == 0 else c[1:]
            expr = (ca.DM(rows.A[end, r]) * a + ca.DM(rows.B[end, r]) * cc**2
                    + ca.DM(rows.C[end, r]) * cc + ca.DM(rows.D[end, r]))
            g.append(expr)
            lbg.append(np.full(N, rows.lo[r]))
            ubg.append(np.full(N, rows.hi[r]))
    T = ca.sum1(2 * ca.DM(h) / (c[:-1] + c[1:] + 1e-300))
    eps = constraints.zero_inertia_eps
    lim = constraints.limits
    free = [asked or bool(np.all(np.abs(rows.A[k]) <= eps))
            for asked, k in zip(lim.free, (0, -1))]
    c_hi = np.sqrt(np.minimum(rows.x_velocity, 1e12))
    c_lo = np.zeros(N + 1)
    # Given end speeds are equality constraints, not fixed bounds: IPOPT would take a
    # fixed variable out of the problem, and a row that depends on it alone (a
    # zero-inertia point at an end speed on the limit curve) becomes a constant that
    # IPOPT reports as an infeasible problem.
    for k, fixed, speed in ((0, not free[0], lim.start_speed), (N, not free[1], lim.end_speed)):
        if fixed:
            g.append(c[k] - speed)
            lbg.append(np.zeros(1))
            ubg.append(np.zeros(1))
    if warm_start is not None:
        c_init = np.minimum(warm_start.sdot(s), c_hi)
    else:
        c_init = np.minimum(0.5 * c_hi, 1.0)
    c_init = np.clip(c_init, c_lo, c_hi)
    for k, fixed, speed in ((0, not free[0], lim.start_speed), (N, not free[1], lim.end_speed)):
        if fixed:
            c_init[k] = speed
    a_init = (c_init[1:] ** 2 - c_init[:-1] ** 2) / (2 * h)
    nlp = {"x": ca.vertcat(c, a), "f": T, "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": tol,
            "ipopt.max_iter": max_iter, "ipopt.sb": "yes"}
    solver = ca.nlpsol("collocation", "ipopt", nlp, opts)
    build = time.perf_counter() - t0
    sol = solver(x0=np.concatenate([c_init, a_init]),
                 lbx=np.concatenate([c_lo, np.full(N, -np.inf)]),
                 ubx=np.concatenate([c_hi, np.full(N, np.inf)]),
                 lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    stats = solver.stats()
    if not stats["success"]:
        raise SolverError(f"collocation on {N} cells did not converge: IPOPT says "
                             f"{stats['return_status']}")
    xs = np.array(sol["x"]).reshape(-1)
    cs, acc = xs[:N + 1], xs[N + 1:]
    x = cs**2
    profile = PathProfile(s, x[:-1], x[1:], 2 * acc, 2 * acc, method="collocation", grid=N)
    profile.info.update(solve_time=time.perf_counter() - t0, build_time=build,
                        iterations=int(stats["iter_count"]), free_ends=free)
    return profile


@dataclass(frozen=True)
class CrossCheck:
    """How two profiles of the same problem compare.

    ``time_a``, ``time_b``: traversal times (s); ``relative_time_difference``:
    ``(time_b - time_a) / time_a``; ``max_speed_difference``: the largest
    ``|s'_a - s'_b|`` on the finer grid of the two (1/s), at ``where_s``.
    """

    time_a: float
    time_b: float
    relative_time_difference: float
    max_speed_difference: float
    where_s: float

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in self.__dict__.items()}


def cross_check(a: PathProfile, b: PathProfile) -> CrossCheck:
    """Compare two profiles: traversal time and speed along ``s``."""
    s = a.s if a.s.size >= b.s.size else b.s
    s = s[1:-1]
    diff = np.abs(a.sdot(s) - b.sdot(s))
    k = int(np.argmax(diff))
    return CrossCheck(a.traversal_time, b.traversal_time,
                      (b.traversal_time - a.traversal_time) / a.traversal_time,
                      float(diff[k]), float(s[k]))
