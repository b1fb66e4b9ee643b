"""How well a run followed the path (paper section 7).

* path error: distance from ``q(t)`` to the nearest point of the whole curve
  ``{f(s)}`` - not to the reference point ``f(s(t))``;
* tracking error: ``|f(s(t)) - q(t)|``;
* traversal time: the first time the reference has arrived (``s = sf``, where it
  then holds ``s' = s'' = 0``) with the robot within
  :data:`~timescale.tolerances.END_TOLERANCE_Q` of ``f(sf)`` in every joint;
  ``reference_arrival_time`` is the first time ``s = sf`` (the rest is the robot
  settling onto ``f(sf)``); ``end_error``: ``max_i |q_i - f_i(sf)|`` when the run ended
  (which it also does once the robot comes to rest after the reference has arrived,
  :data:`~timescale.tolerances.END_REST_SPEED`);
* saturation fraction: the fraction of time some joint's commanded torque is at
  or beyond its limit;
* ``min_gamma``: how far Algorithm 2 scaled the nominal profile down;
* a run whose state or command becomes NaN or infinite has diverged: it ends there, never
  as "reached the end" (:func:`diverged_index`).
"""

from __future__ import annotations

import numpy as np

from ..path.paths import JointPath
from ..tolerances import (
    DIVERGED_MAGNITUDE,
    END_REST_SPEED,
    END_TOLERANCE_Q,
    SATURATED_RELATIVE,
    STALL_SPEED_FRACTION,
    STALL_WINDOW,
)
from .closed_loop import RunRecord
from .loop_config import LoopConfig

#: Samples of the curve for the coarse nearest-point search, and the iterations of the
#: bracketed Newton search on ``s`` that refines each candidate.
CURVE_SAMPLES = 401
REFINE_ITERATIONS = 10


def _refine(path: JointPath, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The nearest point of ``f`` on ``[lo, hi]`` to each ``q``, from the middle: Newton on
    ``g(s) = d/ds |q - f(s)|^2 / 2`` kept inside a bracket that every step shrinks by the
    sign of ``g``, bisecting where Newton would leave it or the curvature is negative
    (near a clamped end ``f'`` vanishes and Newton alone stalls).  Returns the least
    distance met."""
    best = np.full(q.shape[0], np.inf)
    u = 0.5 * (lo + hi)  # (not an end: where f' = 0 there, the sign of g is round-off)
    for _ in range(REFINE_ITERATIONS):
        f, fd, fdd = path(u)
        r = q - f
        best = np.minimum(best, (r * r).sum(axis=1))
        g = -(r * fd).sum(axis=1)
        h = (fd * fd).sum(axis=1) - (r * fdd).sum(axis=1)
        lo, hi = np.where(g < 0, u, lo), np.where(g < 0, hi, u)
        newton = u - g / np.where(h > 0, h, 1.0)
        ok = (h > 0) & (newton >= lo) & (newton <= hi)
        u = np.where(ok, newton, 0.5 * (lo + hi))
    return np.sqrt(np.minimum(best, ((q - path(u)[0]) ** 2).sum(axis=1)))


def path_error(path: JointPath, q: np.ndarray, s_hint: np.ndarray | None = None) -> np.ndarray:
    """Distance (N,) from each ``q`` (N, n) to the curve ``{f(s) : s0 <= s <= sf}``.

    Coarse search on :data:`CURVE_SAMPLES` points (squared distances by one matrix
    product), then a bracketed Newton search (:data:`REFINE_ITERATIONS` steps) in each of
    the two coarse cells beside the best point, and another around ``s_hint`` (N,) if given
    (the reference's ``s``: the nearest point is mostly near it).  Every candidate is a
    point of the curve, so the result never under-estimates the distance;
    ``tests/test_metrics.py`` holds it to a brute-force search on 10^5 samples to 1e-9
    of the path's size, clamped ends included.
    """
    q = np.atleast_2d(np.asarray(q, float))
    s = path.grid(CURVE_SAMPLES)
    curve = path(s)[0]
    cc = (curve * curve).sum(axis=1)
    best = np.empty(q.shape[0], dtype=int)
    for a in range(0, q.shape[0], 4096):  # chunks keep memory small
        qa = q[a:a + 4096]
        best[a:a + 4096] = np.argmin(cc[None, :] - 2.0 * qa @ curve.T, axis=1)
    at = s[best]
    dist = np.minimum.reduce([np.sqrt(((q - curve[best]) ** 2).sum(axis=1)),
                              _refine(path, q, s[np.maximum(best - 1, 0)], at),
                              _refine(path, q, at, s[np.minimum(best + 1, s.size - 1)])])
    if s_hint is not None:
        cell = 2.0 * (path.sf - path.s0) / (CURVE_SAMPLES - 1)
        hint = np.clip(np.asarray(s_hint, float).reshape(-1), path.s0, path.sf)
        dist = np.minimum(dist, _refine(path, q, np.maximum(hint - cell, path.s0),
                                        np.minimum(hint + cell, path.sf)))
    return dist


def stall_index(cfg: LoopConfig, rec: RunRecord) -> int | None:
    """The first step at which the reference has stalled (see
    :data:`~timescale.tolerances.STALL_SPEED_FRACTION`), or None."""
    window = int(round(STALL_WINDOW / cfg.dt))
    if rec.s.size <= window:
        return None
    prof = cfg.profile.profile
    least = STALL_SPEED_FRACTION * (prof.sf - prof.s0) / prof.traversal_time * STALL_WINDOW
    stuck = (rec.s[window:] - rec.s[:-window] < least) & (rec.s[window:] < cfg.path.sf)
    return int(np.argmax(stuck)) + window if stuck.any() else None


def end_masks(cfg: LoopConfig, rec: RunRecord):
    """Per recorded state: ``gap = max_i |q_i - f_i(sf)|``, whether the reference has
    arrived, whether the run is done (arrived, robot within END_TOLERANCE_Q) and whether
    the robot rests after arrival (slower than END_REST_SPEED)."""
    gap = np.abs(rec.q - cfg.path(cfg.path.sf)[0]).max(axis=1)
    arrived = rec.s >= cfg.path.sf
    done = arrived & (gap <= END_TOLERANCE_Q)
    rest = arrived & (np.abs(rec.qd).max(axis=1) <= END_REST_SPEED)
    return gap, arrived, done, rest


def diverged_index(rec: RunRecord) -> int | None:
    """The first recorded state that is not finite or beyond
    :data:`~timescale.tolerances.DIVERGED_MAGNITUDE` (any of ``q, q', s, s', x_f``), or that
    follows a step whose torque command or ``s''`` was not finite: the loop diverged there
    (a step too long for its dynamics; :mod:`timescale.simulation.stability` refuses what
    it can see beforehand).  None if there is none."""
    n = rec.n
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(rec.z[:, :2 * n + 3]) <= DIVERGED_MAGNITUDE).all(axis=1)  # NaN too
    step = ~np.isfinite(rec.y[:, :2 * n + 1]).all(axis=1)   # tau_cmd, tau, s''
    bad[1:1 + step.size] |= step[:bad.size - 1]
    return int(np.argmax(bad)) if bad.any() else None


def _finite_part(rec: RunRecord, k: int) -> RunRecord:
    """The record up to state ``k - 1`` (at least the first state)."""
    k = max(k, 1)
    return RunRecord(rec.t[:k], rec.z[:k], rec.y[:max(k - 1, 1)], rec.n, rec.info)


def run_ended(cfg: LoopConfig, rec: RunRecord) -> bool:
    """Whether ``rec`` already holds the end of the run (see :func:`run_metrics`)."""
    if diverged_index(rec) is not None:
        return True
    _, _, done, rest = end_masks(cfg, rec)
    return bool(done.any() or rest.any()) or stall_index(cfg, rec) is not None


def run_metrics(cfg: LoopConfig, rec: RunRecord) -> dict:
    """The metrics of a run, with how it ended.

    ``reached_end``: whether ``s = sf`` with ``|q - f(sf)|_inf <= END_TOLERANCE_Q``
    happened; then ``traversal_time`` is the first such time and the traces
    stop there; otherwise it is None and ``end_reason`` says why: a run whose state became
    non-finite first (:func:`diverged_index`) has ``diverged`` (its metrics are those of
    its finite part), never "reached the end".
    """
    path = cfg.path
    diverged = diverged_index(rec)
    if diverged is not None:
        full, rec = rec, _finite_part(rec, diverged)
    gap, arrived, done, rest = end_masks(cfg, rec)
    reached = bool(done.any())
    stall = None if reached or rest.any() else stall_index(cfg, rec)
    k_end = (int(np.argmax(done)) if reached else int(np.argmax(rest)) if rest.any()
             else stall if stall is not None else rec.t.size - 1)
    t = rec.t[:k_end + 1]
    q = rec.q[:k_end + 1]
    pe = path_error(path, q, rec.s[:k_end + 1])
    ref = path(np.clip(rec.s[:k_end + 1], path.s0, path.sf))[0]
    tracking = np.linalg.norm(ref - q, axis=1)
    steps = max(k_end, 1)
    tmax = cfg.plant.torque_limits
    sat = (np.abs(rec.tau_cmd[:steps]) >= tmax * (1 - SATURATED_RELATIVE)).any(axis=1)
    dt = np.diff(rec.t[:steps + 1])
    if reached:
        reason = "reached the end"
    elif stall is not None:
        reason = (f"stalled at s = {rec.s[k_end]:.6g}: the reference advanced less than "
                  f"{STALL_SPEED_FRACTION:g} of the profile's mean speed over the last "
                  f"{STALL_WINDOW:g} s (s' = {rec.sdot[k_end]:.3g}, gamma = "
                  f"{rec.gamma[max(min(k_end, rec.gamma.size) - 1, 0)]:.3g})")
    elif rest.any():
        reason = (f"came to rest {gap[k_end]:.3g} from f(sf), outside the end tolerance "
                  f"{END_TOLERANCE_Q:g}: the model error leaves a steady offset")
    elif diverged is not None:   # (after a stall or a rest the run had ended already)
        reason = (f"diverged at t = {full.t[diverged]:.6g} s (s = {rec.s[-1]:.6g}): the "
                  "simulated state or torque command became NaN or infinite - the loop is "
                  f"unstable at its step dt = {cfg.dt:g} s; a shorter dt or smaller gains")
    elif arrived[-1]:
        reason = (f"time limit {rec.t[-1]:.6g} s reached with the reference at the end and "
                  f"the robot {gap[-1]:.3g} from f(sf) (tolerance {END_TOLERANCE_Q:g})")
    else:
        reason = f"time limit {rec.t[-1]:.6g} s reached at s = {rec.s[-1]:.6g}"
    return {
        "reference_arrival_time": float(rec.t[int(np.argmax(arrived))]) if arrived.any()
        else None,
        "reached_end": reached,
        "traversal_time": float(t[-1]) if reached else None,
        "end_error": float(gap[k_end]),
        "max_path_error": float(pe.max()),
        "rms_path_error": float(np.sqrt(np.trapezoid(pe**2, t) / max(t[-1] - t[0], 1e-300))
                                if t.size > 1 else pe[0]),
        "max_tracking_error": float(tracking.max()),
        "saturation_fraction": float(np.sum(dt * sat) / max(np.sum(dt), 1e-300)),
        "min_gamma": float(rec.gamma[:steps].min()),
        "end_reason": reason,
        "diverged": reason.startswith("diverged"),
        "end_index": k_end,
        "s_of_max_path_error": float(rec.s[int(np.argmax(pe))]),
    }
