"""Minimum-time phase-plane planner (numerical integration, Bobrow / Shin-McKay /
Pfeiffer-Johanni), in the robust form of a backward and a forward sweep.

With ``x = s'^2`` the dynamics along the path are ``dx/ds = 2 s''`` and every
constraint row bounds ``s''`` between ``u_min(s, x)`` and ``u_max(s, x)``
(:mod:`timescale.planning.constraints`; viscous friction enters through ``sqrt(x)``,
exactly).  The admissible region is ``0 <= x <= x_mvc(s)``, the maximum
velocity curve (MVC), where ``u_min <= u_max`` and the velocity limits hold.

1. **Backward sweep** (the controllable set): from ``x(sf) = s'_end^2``
   integrate ``dx/ds = 2 u_min`` backwards, clamped to the MVC:
   ``K(s) = min(x_mvc(s), backward step of K)``.  The clamps restart the
   integration on the MVC: they are the backward curves from every switch point.
2. **Forward sweep**: from ``x(s0) = s'_start^2`` integrate ``dx/ds = 2 u_max``
   forwards, clamped to ``K``.  The result is the lower envelope of the forward
   and backward curves: the bang-bang minimum-time profile.
3. Where a forward curve meets a backward one inside a cell, the crossing is
   located on the two cubic arcs and becomes a node of the profile.

Both sweeps integrate with RK4 in C, one call per sweep over the whole grid, and the
MVC (the smallest root over pairs of rows, per node) is C too: the planner core,
:mod:`timescale.planning.core`, built at install.  The result is then
re-checked densely by :mod:`timescale.planning.recheck` and, where the cubic cells overshoot a
limit between nodes, the limits are tightened by the excess and the plan is made again.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..errors import InfeasiblePathError, NotAdmissibleError, TimescaleError
from ..tolerances import (
    BACKOFF_ROUNDS,
    BACKOFF_TIME_BUDGET,
    CERTIFY_TOLERANCE,
    FINER_GRID_WARN_ABOVE,
    MVC_ZERO_RELATIVE,
    NOT_ADMISSIBLE_ABOVE,
    ON_CURVE_RELATIVE,
    REFINE_ABOVE,
    REFINE_MAX_DEPTH,
    REFINE_MAX_FACTOR,
    REFINE_MAX_LEVELS,
    REFINE_MIN_BUDGET,
    REFINE_SLIDE_DEPTH,
    REFINE_VELOCITY_ABOVE,
    ROUND_OFF_RELATIVE,
    STANDSTILL_REFINE_ROUNDS,
    STANDSTILL_RELATIVE,
    STUCK_ABOVE,
)
from .admissibility import Certificate, SubGrid, certify
from .assembly import assemble
from .constraints import ConstraintRows, PathConstraints
from .grid_nodes import corner_points, plan_grid
from .margins import Margins
from .phase_sweeps import SweepMemo, _coef_stack, _reversed_stack
from .profile import PathProfile


# -- the planner ------------------------------------------------------------------
def _describe_static_violation(rows: ConstraintRows, k: np.ndarray) -> str:
    """Which row fails at ``s' = 0`` at the nodes ``k``: the label and the bound."""
    D = rows.D[k]
    over = np.maximum(D - rows.hi, rows.lo - D) / (rows.hi - rows.lo) * 2
    worst = np.unravel_index(np.argmax(over), over.shape)
    r = worst[1]
    need = D[worst]
    return (f"{rows.labels[r]} needs {need:.6g} at rest, outside its limits "
            f"[{rows.lo[r]:.6g}, {rows.hi[r]:.6g}]")


def _intervals(s: np.ndarray, mask: np.ndarray) -> str:
    idx = np.flatnonzero(mask)
    return f"s in [{s[idx[0]]:.6g}, {s[idx[-1]]:.6g}]"


def _mvc_label(rows: ConstraintRows, x_mvc: np.ndarray, k: int) -> str:
    """The limit that sets the MVC at node k."""
    if x_mvc[k] >= rows.x_velocity[k] * (1 - ON_CURVE_RELATIVE):
        return rows.velocity_labels[rows.velocity_binding[k]]
    x = np.array([x_mvc[k]])
    sub = replace(rows, s=rows.s[k:k + 1], A=rows.A[k:k + 1], B=rows.B[k:k + 1],
                  C=rows.C[k:k + 1], D=rows.D[k:k + 1], x_velocity=rows.x_velocity[k:k + 1])
    rest = sub.B * x[:, None] + sub.C * np.sqrt(x)[:, None] + sub.D
    slack = np.minimum(sub.hi - rest, rest - sub.lo)[0] / (sub.hi - sub.lo)
    return rows.labels[int(np.argmin(slack))]


def plan_phase_plane(constraints: PathConstraints, grid: int = 1000,
                     _refined: int = 0) -> PathProfile:
    """The minimum-time profile by the phase-plane method (see the module docstring).

    The sweeps run on the grid; the profile's cubic cells are then checked against
    every limit between the nodes (:func:`timescale.planning.admissibility.certify`).  Where a
    cell overshoots by more than :data:`~timescale.tolerances.REFINE_ABOVE` it is split
    in two (each cell at most :data:`~timescale.tolerances.REFINE_MAX_DEPTH` times, and up
    to :data:`~timescale.tolerances.REFINE_MAX_FACTOR` times the grid's cells in all);
    where it overshoots by less, its limits are tightened there only; and the
    sweeps run again.  ``info["backoff"]`` says how many rounds, cells refined and backed
    off, and how the time changed from the first sweep; ``info["certified_ratio"]`` is
    the largest limit ratio left on the profile.

    Args:
        constraints: robot, path and limits.
        grid: number of cells along ``s`` (breakpoints of the path are nodes).

    Raises:
        InfeasiblePathError: some ``s`` admits no motion at all (e.g. gravity needs
            more torque than the limit), the admissible speed falls to zero inside the
            path, or the start or end speed lies above what the limits allow.
    """
    if not (isinstance(grid, (int, np.integer)) and grid >= 4):
        raise TimescaleError(f"grid {grid!r}: expected an integer >= 4")
    t_start = time.perf_counter()
    path = constraints.dynamics.path
    points = corner_points(constraints, int(grid))
    singular = points[0]
    sub = SubGrid.build(plan_grid(constraints, int(grid), points))
    rows_all = constraints.rows(sub.points)
    halves, rows_half = _halves(sub, rows_all)
    eps = constraints.zero_inertia_eps
    margins = Margins(sub, rows_all.n_rows, (path.sf - path.s0) / grid)
    max_cells = REFINE_MAX_FACTOR * max(sub.s.size - 1, REFINE_MIN_BUDGET)
    depth = np.zeros(sub.s.size - 1, dtype=int)  # how often each cell has been halved
    first_time = cert = None
    memo = SweepMemo()
    warnings: list[str] = []
    refined = 0
    for _ in range(BACKOFF_ROUNDS + 1):
        try:
            profile = _solve(halves, margins.apply(rows_half, 2), eps, constraints,
                             lambda q, m=margins: m.apply_at(constraints.rows(q)), memo=memo)
        except InfeasiblePathError:
            if not margins.active:
                raise
            # backing off made a requested end speed infeasible: keep the last profile
            warnings.append("backing off further would put a requested end speed above "
                            "the limits; the profile keeps its last back-off")
            break
        cert = certify(profile, sub, rows_all, constraints, cert)
        if first_time is None:
            first_time = profile.traversal_time
        if cert.holds(CERTIFY_TOLERANCE) or margins.rounds == BACKOFF_ROUNDS:
            break
        # A torque (or acceleration) excess on a slide along the joint-velocity limit is
        # mostly the slide being inadmissible between two nodes: a few halvings let the
        # sweeps see where it must end; past that, refining does not help and backing
        # off does.  Everything else is refined first.
        grid_cell = np.clip(np.searchsorted(sub.s, profile.s[:-1], side="right") - 1, 0,
                            depth.size - 1)
        settled = np.asarray(profile.info["on_velocity_limit"]) & (
            depth[grid_cell] >= REFINE_SLIDE_DEPTH)
        cut = Certificate(np.where(settled[:, None], 0.0, cert.excess), cert.velocity_excess,
                          cert.max_ratio, cert.worst_s, cert.worst_row)
        excess = margins.worst_excess(profile, cut)
        # levels of halving: the overshoot of a smooth cell falls as h^3, so a cell that
        # overshoots by e is split into 2^k, k = log_8(e / REFINE_ABOVE) (1 to 3)
        levels = np.where(excess > REFINE_ABOVE, np.clip(np.ceil(
            np.log(np.maximum(excess, REFINE_ABOVE) / REFINE_ABOVE) / np.log(8.0)), 1,
            REFINE_MAX_LEVELS), 0)
        # over the joint-velocity limit curve (a cubic across a smooth curve: the error
        # falls as h^4) one halving per round, from far smaller overshoots: backing the
        # curve off instead would dip the profile under it, which a requested end speed
        # on the curve may not allow
        vel_excess = np.zeros(depth.size)
        np.maximum.at(vel_excess, grid_cell, cert.velocity_excess)
        # (as many halvings at once as an error falling at least as h^2 needs to get
        # under REFINE_VELOCITY_ABOVE: next to a corner of the MVC it falls no faster)
        vel_levels = np.clip(np.ceil(np.log(np.maximum(vel_excess, REFINE_VELOCITY_ABOVE)
                                            / REFINE_VELOCITY_ABOVE) / np.log(4.0)), 1,
                             REFINE_MAX_LEVELS)
        levels = np.where((levels == 0) & (vel_excess > REFINE_VELOCITY_ABOVE), vel_levels,
                          levels)
        # a cell whose overshoot the last round's back-off did not halve is refined too:
        # backing off more would only move the profile further from what its cubic can
        # follow there (seen: an overshoot growing by a quarter each round)
        stuck = (excess > STUCK_ABOVE * CERTIFY_TOLERANCE) & (excess > 0.5 * margins.last_excess)
        levels = np.where((levels == 0) & stuck, 1, levels)
        # where backing off would cost time, refine instead: the cheapest cells are
        # backed off while their estimated cost adds up to BACKOFF_TIME_BUDGET of T, the
        # others are split (the overshoot, and with it the cost, falls as h^3: one level
        # per factor 8 above their share of the budget)
        cost = np.where((excess > CERTIFY_TOLERANCE) & (levels == 0),
                        margins.cost(profile, cut, rows_all.take(sub.nodes)), 0.0)
        order = np.argsort(cost)
        dear = np.zeros(cost.size, bool)
        dear[order] = np.cumsum(cost[order]) > BACKOFF_TIME_BUDGET
        share = BACKOFF_TIME_BUDGET / max(int((cost > 0).sum()), 1)
        levels = np.where(dear, np.clip(np.ceil(np.log(np.maximum(cost, share) / share)
                                                / np.log(8.0)), 1, REFINE_MAX_LEVELS),
                          levels)
        levels = np.minimum(levels, REFINE_MAX_DEPTH - depth).astype(int)
        pieces = 2 ** levels
        room = max_cells - (sub.s.size - 1)
        if (pieces - 1).sum() > room:
            # the grid has grown as far as it may: split the costliest cells that still
            # fit, back off the rest
            order = np.argsort(-np.maximum(cost, excess))
            fits = np.zeros(levels.size, bool)
            fits[order] = np.cumsum((pieces - 1)[order]) <= room
            levels = np.where(fits, levels, 0)
            pieces = 2 ** levels
        split = levels > 0
        # cells refined this round are not backed off; the others are, at once
        margins.widen(profile, cert, CERTIFY_TOLERANCE, skip=split)
        if split.any():
            frac = [np.arange(1, p) / p for p in pieces[split]]
            h = np.diff(sub.s)[split]
            inserted = np.concatenate([sub.s[:-1][split][i] + f * h[i] for i, f in
                                       enumerate(frac)])
            s_new = np.sort(np.concatenate([sub.s, inserted]))
            depth = np.repeat(depth + levels, pieces)
            sub = SubGrid.build(s_new)
            rows_all = constraints.rows_extended(rows_all, sub.points)
            halves, rows_half = _halves(sub, rows_all)
            margins = margins.remapped(sub)
            refined += int(split.sum())
    if not cert.holds(CERTIFY_TOLERANCE):
        label = "velocity" if cert.worst_row < 0 else rows_all.labels[cert.worst_row]
        if cert.max_ratio > 1 + NOT_ADMISSIBLE_ABOVE:
            bend = float(np.abs(path(sub.points)[2]).max())
            raise NotAdmissibleError(
                f"the plan cannot be made to hold {label} between grid points: it exceeds "
                f"it by {(cert.max_ratio - 1) * 100:.3g} % at s = {cert.worst_s:.6g} after "
                f"{margins.rounds} rounds of refining and backing off {sub.s.size - 1} cells; "
                f"the path bends too sharply for the grid (|f''| up to {bend:.3g}): smooth "
                f"the waypoints or plan with a finer grid")
        warnings.append(f"the profile exceeds {label} by {cert.max_ratio - 1:.3g} (relative) "
                        f"at s = {cert.worst_s:.6g} after {margins.rounds} back-off rounds; "
                        "a finer grid will do better")
    rest = standstill(profile)
    if rest is not None:
        # never a profile at rest inside the path: where the limits at rest (gravity)
        # prove there is no motion, refuse, naming the joint; else a finer grid (whose
        # cells need less back-off) until it moves
        _check_no_standstill(sub.s, np.interp(sub.s, profile.s, np.r_[profile.xa,
                                                                      profile.xb[-1]]),
                             rows_all.take(sub.nodes), constraints, rest)
        if _refined < STANDSTILL_REFINE_ROUNDS:
            return plan_phase_plane(constraints, 2 * int(grid), _refined + 1)
        raise NotAdmissibleError(
            f"the plan comes to rest inside the path for s in [{rest[0]:.6g}, {rest[1]:.6g}] "
            f"at grid {grid} though the limits at rest allow a motion there: plan with "
            "another grid, or loosen the limits a little")
    gain = _finer_grid_gain(profile, first_time, margins, halves, rows_half, eps, constraints)
    if gain > FINER_GRID_WARN_ABOVE:
        warnings.append(f"the plan's time {profile.traversal_time:.6g} s may be up to "
                        f"{gain:.2g} (relative) above what a finer grid gives: the limits "
                        "were backed off where the grid could not be refined further; plan "
                        "with a finer grid for the optimum")
    profile.info["solve_time"] = time.perf_counter() - t_start
    profile.info["certified_ratio"] = cert.max_ratio
    profile.info["backoff"] = {**margins.report(), "refined_cells": refined,
                               "time_cost": profile.traversal_time - first_time,
                               "relative_time_cost": profile.traversal_time / first_time - 1,
                               "finer_grid_gain": gain}
    profile.info["warnings"] = warnings
    profile.info["zero_inertia_points"] = sorted(
        [*[e for e, k in zip((path.s0, path.sf), (0, -1))
           if (np.abs(rows_all.A[sub.nodes[k]]) <= eps).any()], *singular.tolist()])
    return profile


def _finer_grid_gain(profile: PathProfile, first_time: float, margins: Margins,
                     halves: SubGrid, rows_half: ConstraintRows, eps: np.ndarray,
                     constraints: PathConstraints) -> float:
    """An upper estimate of how much faster (relative) a finer grid plans the path: the
    certified time over that of the sweeps on the final, refined grid without the
    back-off (whose cubic cells overshoot the limits a little, so that it lies at or under
    the optimum).  Only computed where the cheaper bound, the time over the first round's
    sweeps (on the coarser grid, overshooting more: it overstates the gain several times),
    exceeds :data:`~timescale.tolerances.FINER_GRID_WARN_ABOVE`; 0 where nothing was
    backed off (refining alone makes the time more accurate, not larger than the optimum)."""
    first = profile.traversal_time / first_time - 1
    if not margins.active or first <= FINER_GRID_WARN_ABOVE:
        return max(first, 0.0) if margins.active else 0.0
    free = _solve(halves, rows_half, eps, constraints, constraints.rows)
    return max(profile.traversal_time / free.traversal_time - 1, 0.0)


def _halves(sub: SubGrid, rows: ConstraintRows) -> tuple[SubGrid, ConstraintRows]:
    """The grid of the sweeps (nodes and cell middles) and ``rows`` there."""
    halves, idx = sub.halves()
    return halves, rows.take(idx)


def sweep_time(constraints: PathConstraints, grid: int = 1000) -> float:
    """The minimum traversal time (s) of the sweeps on :func:`plan_phase_plane`'s grid,
    before its cells are certified between the nodes (no refining, no backing off): a
    quarter of the planner's cost or less, for a number - a plant's own minimum time in
    a sweep - rather than a trajectory.  It differs from the certified plan's time by
    that plan's ``info["backoff"]["relative_time_cost"]`` and refining: it was the faster,
    by 2e-6 (lab2, masses 0.85-1.5x) to 5e-5 (ur5, payloads 0-8 kg) relative
    (``tests/test_sweep.py`` holds it under the certified plan's time, within 1e-4).

    Raises:
        InfeasiblePathError: as :func:`plan_phase_plane`.
    """
    if not (isinstance(grid, (int, np.integer)) and grid >= 4):
        raise TimescaleError(f"grid {grid!r}: expected an integer >= 4")
    sub = SubGrid.build(plan_grid(constraints, int(grid)), 2)
    profile = _solve(sub, constraints.rows(sub.points), constraints.zero_inertia_eps,
                     constraints, constraints.rows)
    return float(profile.traversal_time)


def _solve(sub: SubGrid, rows_all: ConstraintRows, eps: np.ndarray,
           constraints: PathConstraints, rows_at=None, clamp_start: bool = False,
           memo: SweepMemo | None = None) -> PathProfile:
    """Sweeps and assembly on ``sub``'s grid with the (possibly tightened) rows;
    ``clamp_start``: a start speed above what the limits allow to still reach the end
    becomes the highest one allowed (a re-plan from a state the new model cannot brake
    from in time: the best it can do) instead of an error; ``memo``: the last round's
    results, to re-use where its inputs were the same (rounds of one plan)."""
    s = sub.s
    rows = rows_all.take(sub.nodes)
    memo = memo or SweepMemo()
    x_mvc = memo.max_velocity_curve(rows, eps)
    bad = x_mvc < 0
    if bad.any():
        raise InfeasiblePathError(
            f"no motion is possible at {_intervals(s, bad)}: "
            f"{_describe_static_violation(rows, np.flatnonzero(bad))}")
    interior = np.zeros(s.size, bool)
    interior[1:-1] = True
    zero = interior & (x_mvc <= MVC_ZERO_RELATIVE * max(1.0, x_mvc.max()))
    if zero.any():
        k = int(np.flatnonzero(zero)[0])
        raise InfeasiblePathError(
            f"the maximum velocity curve reaches zero at {_intervals(s, zero)}: the path "
            f"cannot be traversed there ({_mvc_label(rows, x_mvc, k)} at its limit)")
    lim = constraints.limits
    x_start, x_end = lim.x_ends()
    # Where f'(s) = 0 at an end (a clamped spline), q' = f' s' = 0 whatever s' is:
    # the end speed does not constrain the path speed there, and the fastest
    # profile leaves (or arrives) at the limit given by the rows at that end; the same
    # where the user asks for it (a speed "max").
    free_ends = [asked or bool(np.all(np.abs(rows.A[k]) <= eps))
                 for asked, k in zip(lim.free, (0, -1))]
    if clamp_start:
        x_start = min(x_start, x_mvc[0])
    # the speeds asked for (a free end's 0 passes), before a free end replaces them: a
    # speed the rows cannot hold at an end is refused at either end, f' = 0 or not
    for what, x0, k in (("start", x_start, 0), ("end", x_end, -1)):
        if x0 > x_mvc[k] * (1 + ROUND_OFF_RELATIVE):
            raise InfeasiblePathError(
                f"{what} speed {np.sqrt(x0):.6g} 1/s lies above the maximum velocity curve "
                f"at s = {s[k]:.6g} ({np.sqrt(x_mvc[k]):.6g} 1/s, "
                f"{_mvc_label(rows, x_mvc, k if k >= 0 else s.size - 1)})")
    if free_ends[1]:
        x_end = x_mvc[-1]
    h = np.diff(s)
    cells = np.arange(s.size - 1)
    node, mid = sub.nodes, sub.mids
    coef_f = _coef_stack(rows_all, node[cells], mid, node[cells + 1])
    coef_b = _reversed_stack(coef_f)
    K_rev, Kfree_rev, stiff_rev = memo.scan("backward", x_end, coef_b, rows, eps, -h[::-1],
                                        np.ascontiguousarray(x_mvc[:-1][::-1]))
    K = np.concatenate([K_rev[::-1], [x_end]])
    K_free = np.concatenate([Kfree_rev[::-1], [x_end]])  # backward step before the MVC clamp
    if clamp_start:
        x_start = min(x_start, K[0])
    if x_start > K[0] * (1 + ON_CURVE_RELATIVE) + 1e-300:
        raise InfeasiblePathError(
            f"start speed {np.sqrt(x_start):.6g} 1/s is too high: from s = {s[0]:.6g} the "
            f"limits allow at most {np.sqrt(K[0]):.6g} 1/s and still reach the end at "
            f"{lim.speed_text(1)}")
    if free_ends[0] and not clamp_start:
        x_start = K[0]
    x_next, x_free, stiff_f = memo.scan("forward", x_start, coef_f, rows, eps, h,
                                    np.ascontiguousarray(K[1:]))
    x = np.concatenate([[x_start], x_next])
    if not free_ends[1] and x[-1] < x_end * (1 - ON_CURVE_RELATIVE):
        raise InfeasiblePathError(
            f"end speed {lim.speed_text(1)} cannot be reached: from s = {s[0]:.6g} at "
            f"{np.sqrt(x_start):.6g} 1/s the limits allow at most {np.sqrt(x[-1]):.6g} 1/s at "
            f"s = {s[-1]:.6g}")
    _check_no_standstill(s, x, rows, constraints)
    stiff = stiff_f | stiff_rev[::-1]
    profile = assemble(s, x, x_free, K, K_free, x_mvc, rows, eps,
                        np.asarray(constraints.dynamics.path.breakpoints), stiff, constraints,
                        rows_at or constraints.rows)
    profile.info["free_ends"] = free_ends
    return profile


def standstill(profile: PathProfile) -> tuple[float, float] | None:
    """The first stretch ``(s_a, s_b)`` inside the path where the profile's cubic cells
    come to rest (``s'^2`` at or below :data:`~timescale.tolerances.STANDSTILL_RELATIVE`
    of its largest value, at nine points of each cell; the path's own ends excluded), or
    None.  There the traversal time is unbounded (1e147 s was seen) though every node
    may lie above it."""
    tau = np.linspace(0.0, 1.0, 9)
    M = profile.cells
    k = np.repeat(np.arange(M), tau.size)
    x, _ = profile.evaluate(k, np.tile(tau, M))
    x = x.reshape(M, tau.size)
    top = max(float(np.max(x)), 1e-300)
    low = x <= STANDSTILL_RELATIVE * top
    low[0, 0] = low[-1, -1] = False          # starting and stopping at rest
    cells = np.flatnonzero(low.any(axis=1))
    if not cells.size:
        return None
    run = np.split(cells, np.flatnonzero(np.diff(cells) > 1) + 1)[0]
    return float(profile.s[run[0]]), float(profile.s[run[-1] + 1])


def _check_no_standstill(s, x, rows: ConstraintRows, constraints: PathConstraints,
                         stretch: tuple[float, float] | None = None) -> None:
    """Raise where the profile comes to rest inside the path (at a node of ``s``, or in
    ``stretch``) if the limits at rest prove that no motion exists there (gravity alone
    outside a limit), naming the joint and the stretch; else, at a node, that the speed
    falls to zero there.  (With ``stretch`` and a motion possible: return.)"""
    still = np.zeros(s.size, bool)
    still[1:-1] = x[1:-1] <= ROUND_OFF_RELATIVE * max(float(x.max()), 1e-300)
    if stretch is not None:
        still[1:-1] |= (s[1:-1] >= stretch[0]) & (s[1:-1] <= stretch[1])
    if not still.any():
        return
    k = int(np.flatnonzero(still)[0])
    n = constraints.dynamics.robot.n
    names = constraints.dynamics.robot.joint_names
    D, hi, lo = rows.D[:, :n], rows.hi[:n], rows.lo[:n]
    over = np.maximum(D - hi, lo - D) / hi        # gravity (and the rest at s' = 0) vs limit
    j = int(np.argmax(over[k])) if over[k].max() > 0 else int(np.argmax(over.max(axis=0)))
    bad = over[:, j] > 0
    if bad.any():
        # the stretch of s where joint j's torque at rest lies outside its limits,
        # the one containing (or nearest to) the node where the profile stops
        runs = np.split(np.flatnonzero(bad), np.flatnonzero(np.diff(np.flatnonzero(bad)) > 1) + 1)
        run = min(runs, key=lambda r: 0 if r[0] <= k <= r[-1] else min(abs(r[0] - k),
                                                                        abs(r[-1] - k)))
        worst = run[np.argmax(over[run, j])]
        joint = constraints.dynamics.robot.tree.joints[j]
        unit = "N" if joint.kind == "prismatic" else "N m"
        raise InfeasiblePathError(
            f"the path cannot be traversed: joint {names[j]!r} needs {abs(D[worst, j]):.6g} "
            f"{unit} at rest (gravity) for s in [{s[run[0]]:.6g}, {s[run[-1]]:.6g}], more "
            f"than its limit {hi[j]:.6g} {unit}, and no admissible speed carries the robot "
            f"through (the speed falls to zero at s = {s[k]:.6g})")
    if stretch is not None:
        return
    raise InfeasiblePathError(
        f"the path cannot be traversed: the admissible speed falls to zero at s = {s[k]:.6g} "
        f"({_mvc_label(rows, np.maximum(x, 1e-300), k)})")
