"""The phase-plane profile's cells from its two sweeps: forward arcs, backward arcs,
crossings, slides along the maximum velocity curve (:func:`assemble`).

The numeric core - per node the bounds on ``s''`` at the profile, the MVC's slope, the
nodes that touch the MVC or lose a row's ``s''``; per cell its kind, its end slopes,
whether to use the chord, and where a crossing cell's two arcs meet - runs in the
planner core (``assemble_kernel.c``, :mod:`timescale.planning.core`).  The rest - the
rows at the crossing nodes, inserting them, the labels - is numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tolerances import (
    CROSSING_STEPS,
    MVC_TOUCH_RELATIVE,
    ON_CURVE_RELATIVE,
    ROUND_OFF_RELATIVE,
    STIFF_STEP,
)
from .constraints import ConstraintRows, PathConstraints
from .core import library
from .profile import PathProfile, SwitchPoint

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
    c = _core(s, x, x_free, K, K_free, x_mvc, rows, eps, stiff)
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
    u_node = np.where(np.isfinite(u_node), u_node, 0.0)
    profile.binding = lambda: binding_labels(rows, x, u_node)   # (only when read)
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


def _losing_rows(A: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Nodes (N,) where some row's ``A`` vanishes but not at a neighbour: there the row's
    bound on ``s''`` is a one-sided limit.  (A row that is zero all along, e.g. a joint
    the path does not move, bounds ``s'`` alone everywhere and changes nothing.)"""
    zero = np.abs(A) <= eps
    near = np.zeros_like(zero)
    near[1:] |= ~zero[:-1]
    near[:-1] |= ~zero[1:]
    return (zero & near).any(axis=1)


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


def _core(s, x, x_free, K, K_free, x_mvc, rows, eps, stiff) -> _Core:
    """The numeric core (``core.h``: ``ts_assemble``).  Rows without the joint-velocity
    limit's own curve (``x_velocity_free`` None) read ``x_velocity`` as it, with slope 0."""
    N, R = s.size, rows.n_rows
    f = np.ascontiguousarray
    x_free_v = rows.x_velocity if rows.x_velocity_free is None else rows.x_velocity_free
    slope_v = np.zeros(N) if rows.x_velocity_slope is None else rows.x_velocity_slope
    ins = [f(a, dtype=float) for a in (s, x, x_free, K, K_free, x_mvc, stiff, rows.A, rows.B,
                                       rows.C, rows.D, rows.lo, rows.hi, eps, rows.x_velocity,
                                       x_free_v, slope_v)]
    consts = np.array([1 - MVC_TOUCH_RELATIVE, 1 + ROUND_OFF_RELATIVE, ON_CURVE_RELATIVE,
                       1 - ON_CURVE_RELATIVE, STIFF_STEP])
    node = np.empty((9, N))   # umin, umax, touch, mvc_slope, scale, dscale, stiff up/dn, degen
    cell = np.empty((10, N - 1))  # da, db, chord_a, chord_b, kind, on_mvc, tau, xc, slopes
    library().ts_assemble(N, R, CROSSING_STEPS, *(a.ctypes.data for a in ins),
                          consts.ctypes.data, *(node[i].ctypes.data for i in range(9)),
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
    """Per node of ``rows.s``, the limit nearest to active at ``s'^2 = x``, ``s'' = u``:
    ``"<row label> upper"`` or ``"... lower"``, or ``"<speed label> upper"``."""
    value = rows.A * u[:, None] + rows.B * x[:, None] + rows.C * np.sqrt(x)[:, None] + rows.D
    level = 2 * (value - rows.lo) / (rows.hi - rows.lo) - 1  # -1 at lo, +1 at hi
    r = np.argmax(np.abs(level), axis=1)
    top = np.take_along_axis(level, r[:, None], axis=1)[:, 0]
    use_vel = np.sqrt(x / rows.x_velocity) >= np.abs(top)
    names = [f"{lab} {side}" for lab in rows.labels for side in ("lower", "upper")] + [
        f"{lab} upper" for lab in rows.velocity_labels]
    code = np.where(use_vel, 2 * len(rows.labels) + np.asarray(rows.velocity_binding),
                    2 * r + (top > 0))
    return [names[c] for c in code.tolist()]
