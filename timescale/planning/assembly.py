"""The phase-plane profile's cells from its two sweeps: forward arcs, backward arcs,
crossings, slides along the maximum velocity curve (:func:`assemble`).

The numeric core - per node the bounds on ``s''`` at the profile, the MVC's slope, the
nodes that touch the MVC or lose a row's ``s''``; per cell its kind, its end slopes,
whether to use the chord, and where a crossing cell's two arcs meet - runs in C
(``assemble_kernel.c``: the same operations in the same order, without fused
multiply-adds, so the same bits) or, without a C compiler, in numpy
(:func:`_core_numpy`, its twin; ``tests/test_planner.py`` holds them to the same plan
bit for bit).  The rest - the rows at the crossing nodes, inserting them, the labels -
is numpy either way.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..codegen.compile import compile_c
from ..tolerances import (
    CROSSING_STEPS,
    MVC_TOUCH_RELATIVE,
    ON_CURVE_RELATIVE,
    ROUND_OFF_RELATIVE,
    STIFF_STEP,
)
from .constraints import ConstraintRows, PathConstraints
from .profile import PathProfile, SwitchPoint, hermite

#: use the C core where a compiler is found (False: the numpy twin, for the tests)
USE_KERNEL = True

#: cell kinds of the C core (``assemble_kernel.c``), in code order, and its flags
_BASE_KINDS = ("F", "B", "X", "S", "MX", "XM")
_STIFF, _DEGENERATE = 8, 16
_CROSSING_CODES = (2, 4, 5)
#: every code's label: the base kind, "s" if stiff, "d" if next to a node losing s''
_KIND_LABELS = np.array([_BASE_KINDS[c & 7] + ("s" if c & _STIFF else "")
                         + ("d" if c & _DEGENERATE else "") if (c & 7) < 6 else ""
                         for c in range(32)], dtype=object)


@dataclass
class _Core:
    """What the numeric core gives (module doc): per node ``umin, umax`` (N,), ``touch``
    (N, bool), ``mvc_slope`` (N,); per cell ``da, db`` (N - 1,), ``chord_a, chord_b``,
    ``on_mvc`` (bool), ``kind`` (codes), and for a crossing cell ``tau`` (else NaN), the
    crossing's ``xc`` and the slopes ``slope_f``, ``slope_b`` of the arcs there."""

    umin: np.ndarray
    umax: np.ndarray
    touch: np.ndarray
    mvc_slope: np.ndarray
    da: np.ndarray
    db: np.ndarray
    chord_a: np.ndarray
    chord_b: np.ndarray
    on_mvc: np.ndarray
    kind: np.ndarray
    tau: np.ndarray
    xc: np.ndarray
    slope_f: np.ndarray
    slope_b: np.ndarray


def assemble(s, x, x_free, K, K_free, x_mvc, rows, eps, breaks, stiff,
             constraints: PathConstraints, rows_at) -> PathProfile:
    """Cells from the two sweeps: forward arcs, backward arcs, crossings, MVC slides.

    ``s`` (N,) the nodes, ``x`` (N,) the profile at them, ``x_free`` (N - 1,) the forward
    sweep's step before its clamp, ``K``, ``K_free`` (N,) the backward sweep's, ``x_mvc``
    (N,), ``rows`` at the nodes, ``stiff`` (N - 1,) the sweeps' stiff cells, ``breaks`` the
    path's breakpoints; ``rows_at(s)``: the (tightened) rows at any ``s``, for the crossing
    nodes.
    """
    h = np.diff(s)
    lib = _kernel() if USE_KERNEL else None
    c = (_core_c(lib, s, x, x_free, K, K_free, x_mvc, rows, eps, stiff) if lib is not None
         and rows.x_velocity_free is not None
         else _core_numpy(s, x, x_free, K, K_free, x_mvc, rows, eps, stiff))
    xa, xb, da, db = x[:-1].copy(), x[1:].copy(), c.da, c.db
    _corner_slopes(s, c, x_mvc, rows, da, db)
    idx = np.flatnonzero(np.isin(c.kind & 7, _CROSSING_CODES))
    tau = c.tau[idx]
    starts_on, ends_on = c.touch[idx], c.touch[idx + 1]
    at_start, at_end = tau <= ON_CURVE_RELATIVE, tau >= 1 - ON_CURVE_RELATIVE
    inside = ~at_start & ~at_end
    split, sc = idx[inside], s[idx[inside]] + tau[inside] * h[idx[inside]]
    xc, slope_f, slope_b = c.xc[split], c.slope_f[split], c.slope_b[split]
    if split.size:
        # at a crossing node, as at every other node, an arc's slope is the bound there
        # (the arcs' cubics locate the node; their slopes inside a cell are O(h^3) off)
        lower, upper, _ = rows_at(sc).sddot_bounds(xc, eps)
        blind = _blind_crossings(c, rows, eps, x_mvc, split, starts_on[inside],
                                 ends_on[inside], lower, upper)
        slope_f = np.where(starts_on[inside] | ~np.isfinite(upper), slope_f, 2 * upper)
        slope_b = np.where(ends_on[inside] | ~np.isfinite(lower), slope_b, 2 * lower)
        if blind.any():
            inside[np.flatnonzero(inside)[blind]] = False
            split, sc, xc = split[~blind], sc[~blind], xc[~blind]
            slope_f, slope_b = slope_f[~blind], slope_b[~blind]
    velocity = x_mvc >= rows.x_velocity * (1 - ON_CURVE_RELATIVE)
    on_curve = velocity[:-1] & velocity[1:]
    kind = _KIND_LABELS[c.kind]
    if split.size < idx.size:
        # crossings not inserted: at a cell's end, the one arc; into (out of) a corner of
        # the MVC at a zero-inertia node, the forward (backward) arc (_blind_crossings)
        blind_idx = np.setdiff1d(idx[~at_start & ~at_end], split)
        kind[blind_idx] = [k.replace("XM", "F").replace("MX", "B") for k in kind[blind_idx]]
    # insert the crossing nodes: cell k becomes [s_k, s_c] (first arc) and [s_c, s_k+1]
    pos = split + 1
    S = np.insert(s, pos, sc)
    XA = np.insert(xa, pos, xc)
    XB = np.insert(xb, split, xc)
    DA = np.insert(da, pos, slope_b)
    DB = np.insert(db, split, slope_f)
    # the chord where a node's slope is not to be trusted: of the cell it ends up in
    # (a crossing node's slopes are the arcs' own)
    CA = np.insert(c.chord_a, pos, False)
    CB = np.insert(c.chord_b, split, False)
    chord = (XB - XA) / np.diff(S)
    DA = np.where(CA | ~np.isfinite(DA), chord, DA)
    DB = np.where(CB | ~np.isfinite(DB), chord, DB)
    KIND = np.insert(kind, pos, kind[split] + ">")
    KIND[pos + np.arange(split.size) - 1] = kind[split] + "<"
    ON_MVC = np.insert(c.on_mvc, pos, ends_on[inside] & on_curve[split])
    ON_MVC[pos + np.arange(split.size) - 1] = starts_on[inside] & on_curve[split]
    profile = PathProfile(S, XA, XB, DA, DB, method="phase-plane", grid=h.size,
                          mvc_s=s, mvc_x=x_mvc)
    profile.info["cell_kind"] = KIND.tolist()
    profile.info["on_velocity_limit"] = ON_MVC
    profile.switch_points = _switch_points(s, x, x_mvc, c.touch, rows, eps, breaks)
    u_node = np.clip(0.5 * np.concatenate([da, db[-1:]]), c.umin, np.maximum(c.umax, c.umin))
    profile.binding = binding_labels(rows, x, np.where(np.isfinite(u_node), u_node, 0.0))
    return profile


def _blind_crossings(c: _Core, rows: ConstraintRows, eps, x_mvc, split, starts_on, ends_on,
                     lower, upper) -> np.ndarray:
    """Per crossing cell ``split``, whether it is a forward arc into the MVC (or out of it
    onto a backward arc) at a node where a row loses ``s''`` (a zero-inertia point on the
    MVC: a corner of it) where no arc can meet the MVC: the only ``s''`` it admits at the
    crossing, ``u*``, falls below its slope (``2 u* < dx_mvc/ds`` into it, ``>`` out of it),
    so an exact arc there stays under it and meets it at the corner node only.  Such a cell
    is the one arc to (from) that node, with the chord's slope there (the crossing's
    would be the MVC's ``2 u*``, which no cubic from the arc can follow: an overshoot of the
    same ratio however short the cell).  Sets the chord flag at the node in ``c``."""
    velocity = x_mvc >= rows.x_velocity * (1 - ON_CURVE_RELATIVE)
    corner = _losing_rows(rows.A, eps) & c.touch & ~velocity
    into = ~starts_on & ends_on & corner[split + 1] & (2 * upper < c.slope_b[split])
    out = starts_on & ~ends_on & corner[split] & (2 * lower > c.slope_f[split])
    c.chord_b[split[into]] = True
    c.chord_a[split[out]] = True
    return into | out


def _corner_slopes(s, c: _Core, x_mvc, rows: ConstraintRows, da, db) -> None:
    """One-sided slopes at a corner of the speed limit curve (a node where the joint that
    sets it changes, :func:`~timescale.planning.phase_plane.corner_points`): a slide whose
    two ends are set by different joints takes, at its end on the corner, the slope of the
    joint that sets the rest of it, not that of the joint the node happens to pick (the
    curve has a kink there).  Changes ``da``, ``db`` (N - 1,) in place."""
    j, xv, slopes = rows.velocity_binding, rows.x_velocity_joints, rows.x_velocity_slopes
    if slopes is None or j is None or xv is None or xv.shape[1] < 2:
        return
    on = x_mvc >= rows.x_velocity * (1 - ON_CURVE_RELATIVE)
    cells = np.flatnonzero(((c.kind & 7) == 3) & on[:-1] & on[1:] & (j[:-1] != j[1:]))
    if not cells.size:
        return
    finite = np.isfinite(rows.x_velocity_free)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(finite, rows.x_velocity / np.where(finite, rows.x_velocity_free, 1.0),
                         1.0)
    dscale = np.gradient(scale, s)
    for node, other, d in ((cells, cells + 1, da), (cells + 1, cells, db)):
        joint = j[other]                         # the joint that sets the cell's far end
        here, mine = xv[node, joint], xv[node, j[node]]
        corner = np.abs(here - mine) <= ON_CURVE_RELATIVE * np.abs(mine)
        k, jj = node[corner], joint[corner]
        d[cells[corner]] = slopes[k, jj] * scale[k] + xv[k, jj] * dscale[k]


def _core_numpy(s, x, x_free, K, K_free, x_mvc, rows, eps, stiff) -> _Core:
    """The numeric core in numpy (the twin of ``assemble_kernel.c``)."""
    h = np.diff(s)
    umin, umax, _ = rows.sddot_bounds(x, eps)
    touch = x >= x_mvc * (1 - MVC_TOUCH_RELATIVE)
    clamped = x_free > K[1:] * (1 + ROUND_OFF_RELATIVE) + 1e-300
    xa = x[:-1]
    da, db = 2 * umax[:-1], 2 * umax[1:]
    # backward arcs: the cell starts on the backward curve through K[k+1]
    on_b = clamped & (K_free[:-1] - xa <= ON_CURVE_RELATIVE * np.maximum(K_free[:-1], 1e-300))
    da = np.where(on_b, 2 * umin[:-1], da)
    db = np.where(clamped, 2 * umin[1:], db)
    # slides along the MVC (both ends on it): the MVC's own slope, exact where the
    # joint-velocity limit sets it
    # (clamped or not on the joint-velocity limit curve: a forward arc that just reaches
    # it; elsewhere - the torque rows' MVC, where one s'' alone is admissible - only where
    # neither sweep's arc fits: an arc that lands within MVC_TOUCH_RELATIVE of the MVC at
    # both ends of a short cell, as next to an end on the MVC, is that arc, with its bounds'
    # slopes; the MVC's own slope would leave the only s'' the limits admit there)
    on_speed_curve = x_mvc >= rows.x_velocity * (1 - ON_CURVE_RELATIVE)
    slide = touch[:-1] & touch[1:] & ((on_speed_curve[:-1] & on_speed_curve[1:])
                                      | (clamped & ~on_b))
    mvc_slope = _mvc_slope(s, x_mvc, rows)
    da = np.where(slide, mvc_slope[:-1], da)
    db = np.where(slide, mvc_slope[1:], db)
    # nodes where some row loses s'' (a1_i = 0, or f' = 0 at a clamped spline's
    # end): the bound there is a limit from one side only; use the chord
    # Stiff cells (next to a zero-inertia point, where d u / d x ~ 1/a1): the
    # bound at a node amplifies the node's integration error; use the chord too.
    # (at a zero-inertia node below the MVC the row that loses s'' does not bind, and
    # the bound of the other rows is exact there)
    # (unless the MVC there is the joint-velocity limit curve, strictly below what the
    # rows allow: that curve is smooth through the node, and its own slope is exact -
    # the chord would leave an O(h^2) overshoot on every slide past a zero-inertia node)
    degenerate = _losing_rows(rows.A, eps) & touch & ~on_speed_curve
    # a node's slope comes from the bound that is active there; only where that
    # bound is itself stiff does its value at the node amplify the node's error
    stiff_up, stiff_dn = _stiff_bounds(rows, x, eps, np.minimum(np.r_[h, h[-1]],
                                                                np.r_[h[0], h]))
    stiff_a = np.where(on_b, stiff_dn[:-1], stiff_up[:-1]) & ~slide
    stiff_b = np.where(clamped, stiff_dn[1:], stiff_up[1:]) & ~slide
    cross = clamped & ~on_b & ~slide
    kind = np.where(slide, 3, np.where(clamped, np.where(on_b, 1, 2), 0))
    # In a crossing cell the profile passes from the arc it enters on to the one it
    # leaves on: forward arc -> backward arc, forward arc -> MVC (it reaches the
    # velocity limit, say), or MVC -> backward arc (it leaves it).
    idx = np.flatnonzero(cross)
    up, dn = rows.take(idx + 1), rows.take(idx)
    fwd = (x[idx], x_free[idx], 2 * umax[idx], 2 * up.sddot_bounds(x_free[idx], eps)[1])
    bwd = (K_free[idx], x[idx + 1], 2 * dn.sddot_bounds(K_free[idx], eps)[0], 2 * umin[idx + 1])
    mvc = (x_mvc[idx], x_mvc[idx + 1], mvc_slope[idx], mvc_slope[idx + 1])
    starts_on, ends_on = touch[idx], touch[idx + 1]
    first = tuple(np.where(starts_on, m, f) for m, f in zip(mvc, fwd))
    second = tuple(np.where(ends_on, m, b) for m, b in zip(mvc, bwd))
    kind[idx] = np.where(starts_on, 4, np.where(ends_on, 5, 2))
    tau_c, xc_c, slope_f_c, slope_b_c = _split_crossings(s, first, second, idx)
    # a crossing at a cell's end makes no new cell: the cell is the one arc
    at_start, at_end = tau_c <= ON_CURVE_RELATIVE, tau_c >= 1 - ON_CURVE_RELATIVE
    da[idx] = np.where(at_start, second[2], first[2])
    db[idx] = np.where(at_end, first[3], second[3])
    chord_a = degenerate[:-1] | (stiff & stiff_a)
    chord_b = degenerate[1:] | (stiff & stiff_b)
    kind = kind + np.where(stiff, _STIFF, 0) + np.where(degenerate[:-1] | degenerate[1:],
                                                        _DEGENERATE, 0)
    # cells that follow the MVC (slides, and the MVC part of a crossing cell) ...
    # ... and of those, the ones on the joint-velocity limit curve (both ends set by it)
    velocity = on_speed_curve
    on_curve = velocity[:-1] & velocity[1:]
    on_mvc = slide & on_curve
    on_mvc[idx] = np.where(at_start, ends_on, np.where(at_end, starts_on, False)) & on_curve[idx]
    tau, xc, slope_f, slope_b = (np.full(h.size, np.nan) for _ in range(4))
    tau[idx], xc[idx], slope_f[idx], slope_b[idx] = tau_c, xc_c, slope_f_c, slope_b_c
    return _Core(umin, umax, touch, mvc_slope, da, db, chord_a, chord_b, on_mvc, kind, tau,
                 xc, slope_f, slope_b)


def _kernel():
    """The C core (``assemble_kernel.c``), or None without a C compiler."""
    if not _KERNEL:
        lib = compile_c(Path(__file__).with_name("assemble_kernel.c"),
                        ["-ffp-contract=off"])
        if lib is not None:
            lib.ts_assemble.restype = None
            lib.ts_assemble.argtypes = [ctypes.c_longlong] * 3 + [ctypes.c_void_p] * 37
        _KERNEL.append(lib)
    return _KERNEL[0]


_KERNEL: list = []


def _core_c(lib, s, x, x_free, K, K_free, x_mvc, rows, eps, stiff) -> _Core:
    """The numeric core in C (``assemble_kernel.c``), the same bits as :func:`_core_numpy`."""
    N, R = s.size, rows.n_rows
    f = np.ascontiguousarray
    ins = [f(a, dtype=float) for a in (s, x, x_free, K, K_free, x_mvc, stiff, rows.A, rows.B,
                                       rows.C, rows.D, rows.lo, rows.hi, eps, rows.x_velocity,
                                       rows.x_velocity_free, rows.x_velocity_slope)]
    consts = np.array([1 - MVC_TOUCH_RELATIVE, 1 + ROUND_OFF_RELATIVE, ON_CURVE_RELATIVE,
                       1 - ON_CURVE_RELATIVE, STIFF_STEP])
    node = np.empty((9, N))   # umin, umax, touch, mvc_slope, scale, dscale, stiff up/dn, degen
    cell = np.empty((10, N - 1))  # da, db, chord_a, chord_b, kind, on_mvc, tau, xc, slopes
    lib.ts_assemble(N, R, CROSSING_STEPS, *(a.ctypes.data for a in ins), consts.ctypes.data,
                    *(node[i].ctypes.data for i in range(9)),
                    *(cell[i].ctypes.data for i in range(10)))
    da, db, chord_a, chord_b, kind, on_mvc, tau, xc, slope_f, slope_b = cell
    return _Core(node[0], node[1], node[2] != 0, node[3], da.copy(), db.copy(),
                 chord_a != 0, chord_b != 0, on_mvc != 0, kind.astype(np.int64), tau, xc,
                 slope_f, slope_b)


def illinois(f, lo, hi, f_lo, f_hi, steps: int):
    """The Illinois variant of regula falsi, vectorised: brackets ``[lo, hi]`` with
    ``f(lo) f(hi) < 0`` shrink around the roots (superlinearly).  Returns, per bracket,
    the end where ``|f|`` is smaller."""
    side = np.zeros(lo.shape, dtype=int)  # which end was replaced last: -1 lo, +1 hi
    for _ in range(steps):
        m = np.clip((lo * f_hi - hi * f_lo) / np.where(f_hi != f_lo, f_hi - f_lo, 1.0), lo, hi)
        f_m = f(m)
        left = np.sign(f_m) == np.sign(f_lo)  # the root lies in [m, hi]
        f_hi = np.where(left & (side == -1), 0.5 * f_hi, f_hi)
        f_lo = np.where(~left & (side == 1), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(left, m, lo), np.where(left, f_m, f_lo)
        hi, f_hi = np.where(left, hi, m), np.where(left, f_hi, f_m)
        side = np.where(left, -1, 1)
    return np.where(np.abs(f_lo) <= np.abs(f_hi), lo, hi)



def _stiff_bounds(rows: ConstraintRows, x: np.ndarray, eps: np.ndarray, h: np.ndarray):
    """Per node, whether the active upper (lower) bound on ``s''`` is stiff in ``x``:
    ``h |d(2 u_r)/dx| > STIFF_STEP`` for its row ``r``, ``u_r = (lim - B x - C sqrt(x) - D)/A``."""
    xx = np.maximum(x, 1e-300)[:, None]
    rest = rows.B * xx + rows.C * np.sqrt(xx) + rows.D
    pos, neg = rows.A > eps, rows.A < -eps
    safe = np.where(pos | neg, rows.A, 1.0)
    upper = np.where(pos, (rows.hi - rest) / safe, np.where(neg, (rows.lo - rest) / safe, np.inf))
    lower = np.where(pos, (rows.lo - rest) / safe, np.where(neg, (rows.hi - rest) / safe, -np.inf))
    slope = np.abs(2 * (rows.B + rows.C / (2 * np.sqrt(xx))) / safe)
    k = np.arange(x.size)
    up, dn = np.argmin(upper, axis=1), np.argmax(lower, axis=1)
    return h * slope[k, up] > STIFF_STEP, h * slope[k, dn] > STIFF_STEP


def _mvc_slope(s, x_mvc, rows: ConstraintRows) -> np.ndarray:
    """``d x_mvc / ds`` at the nodes: analytic where the joint-velocity limit sets the MVC
    (``d/ds (v_i / f'_i)^2``, times the back-off factor on it, and that factor's own
    slope), else differences."""
    slope = np.gradient(x_mvc, s)
    on_velocity = x_mvc >= rows.x_velocity * (1 - ON_CURVE_RELATIVE)
    if on_velocity.any():
        x_vel, dx_vel = rows.x_velocity_free, rows.x_velocity_slope
        finite = np.isfinite(x_vel)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(finite, rows.x_velocity / np.where(finite, x_vel, 1.0), 1.0)
        # the rows' curve is the velocity limit times a back-off factor that varies in s
        exact = dx_vel * scale + np.where(finite, x_vel, 0.0) * np.gradient(scale, s)
        slope[on_velocity] = exact[on_velocity]
    return slope


def _losing_rows(A: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Nodes (N,) where some row's ``A`` vanishes but not at a neighbour: there the row's
    bound on ``s''`` is a one-sided limit.  (A row that is zero all along, e.g. a joint
    the path does not move, bounds ``s'`` alone everywhere and changes nothing.)"""
    zero = np.abs(A) <= eps
    near = np.zeros_like(zero)
    near[1:] |= ~zero[:-1]
    near[:-1] |= ~zero[1:]
    return (zero & near).any(axis=1)


def _split_crossings(s, first, second, idx):
    """Where, in the cells ``idx``, the profile passes from one arc to the next.

    ``first`` and ``second``: the two cubics over each cell, as ``(value at start,
    value at end, slope at start, slope at end)`` arrays (first below second at the
    cell's start, above at its end): a forward arc, a backward arc, or the MVC.
    Their difference changes sign once; Illinois finds the root.  Returns, per cell,
    ``tau`` of the crossing, ``x`` there and the slopes of both arcs there.
    """
    h = np.diff(s)[idx]

    def gap(m):  # first minus second: <= 0 at tau = 0, > 0 at tau = 1
        return hermite(*first, h, m)[0] - hermite(*second, h, m)[0]

    zeros, ones = np.zeros(idx.size), np.ones(idx.size)
    g0, g1 = gap(zeros), gap(ones)
    tau = illinois(gap, zeros, ones, np.minimum(g0, 0.0), g1, CROSSING_STEPS)
    tau = np.where(g0 >= 0, 0.0, tau)
    xc, slope_second = hermite(*second, h, tau)
    _, slope_first = hermite(*first, h, tau)
    return tau, xc, slope_first, slope_second


def _switch_points(s, x, x_mvc, touch, rows, eps, breaks) -> list[SwitchPoint]:
    """Groups of consecutive nodes on the MVC, each reported at its middle node."""
    idx = np.flatnonzero(touch)
    groups = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []
    points = []
    for g in groups:
        k = int(g[len(g) // 2])
        if x[k] <= 0 and (k == 0 or k == s.size - 1):
            continue  # starting or stopping at rest is not a switch
        lo_k, hi_k = max(k - 1, 0), min(k + 1, s.size - 1)
        crosses = (np.abs(rows.A[k]) <= eps) | (np.sign(rows.A[lo_k]) * np.sign(rows.A[hi_k]) < 0)
        if x_mvc[k] >= rows.x_velocity[k] * (1 - ON_CURVE_RELATIVE):
            kind = "velocity"
        elif breaks.size and np.min(np.abs(breaks - s[k])) <= ROUND_OFF_RELATIVE * (1 + abs(s[k])):
            kind = "discontinuity"
        elif crosses.any():
            kind = "singular"
        else:
            kind = "tangent"
        points.append(SwitchPoint(float(s[k]), float(np.sqrt(max(x[k], 0.0))), kind))
    return points


def binding_labels(rows: ConstraintRows, x: np.ndarray, u: np.ndarray) -> list[str]:
    """Per node of ``rows.s``, the limit nearest to active at ``s'^2 = x``, ``s'' = u``."""
    value = rows.A * u[:, None] + rows.B * x[:, None] + rows.C * np.sqrt(x)[:, None] + rows.D
    level = 2 * (value - rows.lo) / (rows.hi - rows.lo) - 1  # -1 at lo, +1 at hi
    r = np.argmax(np.abs(level), axis=1)
    k = np.arange(rows.s.size)
    vel = np.sqrt(x / rows.x_velocity)
    use_vel = vel >= np.abs(level[k, r])
    labels = np.asarray(rows.labels, dtype=object)[r] + np.where(level[k, r] > 0, " upper",
                                                                 " lower")
    vlabels = np.asarray(rows.velocity_labels, dtype=object)[rows.velocity_binding] + " upper"
    return np.where(use_vel, vlabels, labels).tolist()
