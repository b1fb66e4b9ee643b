"""The planned velocity profile ``x(s) = s'^2``: the one representation of the trajectory.

A :class:`PathProfile` is pure data: cells ``[s_k, s_{k+1}]``, each holding
``x`` and ``dx/ds`` at its two ends; inside a cell ``x`` is the cubic Hermite
through those four numbers.  Everything else is derived from it, exactly:

* the path speed ``s' = sqrt(x(s))``;
* the path acceleration ``s'' = (1/2) dx/ds`` of that same cubic (continuous
  inside a cell, it may jump at a node: a bang-bang switch);
* the time law ``t(s) = integral ds / sqrt(x)`` (per cell, by Gauss-Legendre
  quadrature, after a substitution that removes the ``1/sqrt`` singularity where
  the path starts or stops at rest) and its inverse ``s(t)``, solved to round-off.

Planned profiles are continuous in ``x`` (``xb[k] == xa[k+1]``); a hand-made
reference profile (the paper's Figure 2) may jump.  A profile is saved and
loaded bit for bit (:meth:`PathProfile.arrays`, :meth:`PathProfile.from_arrays`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..errors import TimescaleError

#: Gauss-Legendre nodes and weights on [0, 1], 8 points per half interval (the
#: time law's quadrature: ~1e-15 relative on the cells of a plan).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W

#: A half interval whose outer end has ``x`` below this fraction of ``x`` at the
#: interval's middle is integrated with the substitution ``tau = end -+ half w^2``
#: (``x`` may vanish there: starting or stopping at rest); others directly.
_SINGULAR_END = 0.05

#: Iterations of the safeguarded Newton solve of ``t(s) = t`` (it converges in 3-6).
_INVERSE_STEPS = 40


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


def _quadrature(t0, t1, x_of):
    """Nodes ``tau`` (..., 16) and weights on ``[t0, t1]`` for ``integral g(tau) dtau``
    where ``g ~ 1 / sqrt(x)`` may be singular at either end.

    The interval is split at its middle; each half is mapped from its outer end,
    by ``tau = end -+ half w^2`` where ``x`` nearly vanishes there (which makes
    ``1 / sqrt(x)`` smooth in ``w``), linearly otherwise.  ``x_of(tau)`` gives ``x``.
    """
    t0, t1 = np.asarray(t0, float)[..., None], np.asarray(t1, float)[..., None]
    half = 0.5 * (t1 - t0)
    x_mid = np.abs(x_of(t0 + half))
    taus, weights = [], []
    for end, sign in ((t0, 1.0), (t1, -1.0)):
        singular = np.abs(x_of(end)) < _SINGULAR_END * x_mid
        tau = np.where(singular, end + sign * half * _GL_X**2, end + sign * half * _GL_X)
        w = np.where(singular, _GL_W * 2.0 * half * _GL_X, _GL_W * half)
        taus.append(tau)
        weights.append(w)
    return np.concatenate(taus, axis=-1), np.concatenate(weights, axis=-1)


#: Array fields of a profile, in the order they are saved.
_ARRAYS = ("s", "xa", "xb", "da", "db", "mvc_s", "mvc_x")


@dataclass
class PathProfile:
    """A velocity profile ``x(s) = s'^2`` along the path, and how it was found.

    Attributes:
        s: cell boundaries (M+1,), increasing.
        xa, xb: per cell (M,): ``s'^2`` (1/s^2) at its start and end.
        da, db: per cell (M,): ``d(s'^2)/ds = 2 s''`` (1/s^2 per unit of s) at its ends.
        method: ``"phase-plane"``, ``"collocation"``, ``"toppra"`` or ``"hand-made"``.
        grid: the planner's number of cells.
        switch_points: where the profile touches the boundary of the admissible region.
        mvc_s, mvc_x: the maximum velocity curve ``s'^2`` on the planner's grid.
        binding: per node of ``mvc_s``, the label of the limit closest to active (a
            planner may set a function of no arguments that gives them: it is called when
            ``binding`` is first read, and only then - a planner's intermediate profiles
            never need it).
        info: anything else the planner reports (solve time, back-off, ...), JSON-safe.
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

    def __post_init__(self) -> None:
        self.s = np.asarray(self.s, dtype=float)
        M = self.s.size - 1
        for name in ("xa", "xb", "da", "db"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (M,):
                raise TimescaleError(f"profile {name} has shape {arr.shape}, expected ({M},) "
                                     f"for {M + 1} cell boundaries")
            setattr(self, name, arr)
        if self.s.ndim != 1 or M < 1 or not np.all(np.diff(self.s) > 0):  # NaN: not > 0
            raise TimescaleError(f"profile cell boundaries s (shape {self.s.shape}): expected "
                                 "at least 2 finite values, increasing strictly")
        if not np.all(np.isfinite(self.s)):
            raise TimescaleError(f"profile cell boundaries s end at {float(self.s[-1])!r}: "
                                 "expected finite values")
        if np.any(~np.isfinite(self.xa)) or np.any(~np.isfinite(self.xb)):
            raise TimescaleError("profile s'^2 values must be finite")
        self.h = np.diff(self.s)

    @cached_property
    def t(self) -> np.ndarray:
        """Time (s) at each cell boundary (M+1,), from 0 at ``s0`` (computed when first
        read: a planner's intermediate profiles never need it)."""
        return np.concatenate([[0.0], np.cumsum(self._cell_time(np.arange(self.cells),
                                                                 0.0, 1.0))])

    # -- where ------------------------------------------------------------------
    @property
    def cells(self) -> int:
        return self.h.size

    @property
    def s0(self) -> float:
        return float(self.s[0])

    @property
    def sf(self) -> float:
        return float(self.s[-1])

    @property
    def traversal_time(self) -> float:
        """Time to go from ``s0`` to ``sf`` (s)."""
        return float(self.t[-1])

    def locate(self, s: np.ndarray, side: str = "right") -> tuple[np.ndarray, np.ndarray]:
        """Cell index and ``tau in [0, 1]`` of each ``s`` (clipped to ``[s0, sf]``).

        At a node, ``side="right"`` takes the cell that starts there, ``"left"`` the one
        that ends there (the two one-sided values of ``s''`` at a switch).
        """
        s = np.clip(np.asarray(s, dtype=float), self.s[0], self.s[-1])
        k = np.searchsorted(self.s, s, side=side) - 1
        k = np.clip(k, 0, self.h.size - 1)
        return k, (s - self.s[k]) / self.h[k]

    def evaluate(self, k: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x = s'^2`` and ``dx/ds`` of cells ``k`` at ``tau`` (the raw cubic)."""
        return hermite(self.xa[k], self.xb[k], self.da[k], self.db[k], self.h[k], tau)

    # -- what -------------------------------------------------------------------
    def x(self, s: np.ndarray, side: str = "right") -> tuple[np.ndarray, np.ndarray]:
        """``s'^2`` (negative round-off clipped to 0) and ``d(s'^2)/ds = 2 s''`` at ``s``."""
        shape = np.shape(s)
        x, dx = self.evaluate(*self.locate(np.reshape(s, -1), side))
        return np.maximum(x, 0.0).reshape(shape), dx.reshape(shape)

    def sdot(self, s: np.ndarray) -> np.ndarray:
        """Path speed ``s'(s)`` (1/s)."""
        return np.sqrt(self.x(s)[0])

    def sddot(self, s: np.ndarray, side: str = "right") -> np.ndarray:
        """Path acceleration ``s''(s) = (1/2) d(s'^2)/ds`` (1/s^2)."""
        return 0.5 * self.x(s, side)[1]

    # -- when -------------------------------------------------------------------
    def _cell_time(self, k: np.ndarray, t0, t1) -> np.ndarray:
        """Time (s) to cross ``tau in [t0, t1]`` of cells ``k``: ``integral h dtau / s'``."""
        kk = k[:, None]
        tau, w = _quadrature(np.broadcast_to(t0, k.shape), np.broadcast_to(t1, k.shape),
                             lambda tt: self.evaluate(kk, tt)[0])
        x = self.evaluate(kk, tau)[0]
        return np.sum(w * self.h[k][:, None] / np.sqrt(np.maximum(x, 1e-300)), axis=-1)

    def _time_into(self, k: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Time from the start of cell ``k`` to ``tau`` in it.

        Integrated from the nearer end of the cell, so that where ``x`` vanishes at an
        end (starting or stopping at rest) the singularity is always at an end of the
        quadrature's interval, where the substitution removes it.
        """
        near = tau <= 0.5
        head = self._cell_time(k, 0.0, np.where(near, tau, 0.0))
        tail = (self.t[k + 1] - self.t[k]) - self._cell_time(k, np.where(near, 1.0, tau), 1.0)
        return np.where(near, head, tail)

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Time ``t(s)`` at which the profile reaches ``s`` (s)."""
        shape = np.shape(s)
        k, tau = self.locate(np.reshape(s, -1))
        return (self.t[k] + self._time_into(k, tau)).reshape(shape)

    def s_at(self, t: np.ndarray) -> np.ndarray:
        """The inverse time law ``s(t)`` (``t`` clipped to ``[0, T]``), solved to round-off.

        Per value, a safeguarded Newton iteration on ``tau`` in its cell
        (``d t / d tau = h / s'``), bisection where a Newton step would leave the bracket.
        """
        shape = np.shape(t)
        t = np.clip(np.reshape(np.asarray(t, dtype=float), -1), 0.0, self.traversal_time)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.h.size - 1)
        span = self.t[k + 1] - self.t[k]
        target = t - self.t[k]
        lo, hi = np.zeros(t.size), np.ones(t.size)
        tau = np.where(span > 0, np.clip(target / np.where(span > 0, span, 1.0), 0, 1), 0.0)
        scale = np.maximum(span, 1e-300)
        for _ in range(_INVERSE_STEPS):
            g = self._time_into(k, tau) - target
            lo = np.where(g <= 0, tau, lo)
            hi = np.where(g >= 0, tau, hi)
            x = np.maximum(self.evaluate(k, tau)[0], 0.0)
            step = g * np.sqrt(x) / self.h[k]
            newton = tau - step
            inside = (newton > lo) & (newton < hi) & np.isfinite(newton)
            new = np.where(inside, newton, 0.5 * (lo + hi))
            done = np.abs(g) <= 4e-16 * (scale + np.abs(self.t[k]))
            if done.all():
                break
            tau = np.where(done, tau, new)
        return (self.s[k] + tau * self.h[k]).reshape(shape)

    def state_at_time(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s(t)``, ``s'(t) = sqrt(x(s))`` and ``s''(t) = (1/2) x'(s)`` at times ``t``."""
        s = self.s_at(t)
        x, dx = self.x(s)
        return s, np.sqrt(x), 0.5 * dx

    # -- files ------------------------------------------------------------------
    def arrays(self, prefix: str = "profile_") -> dict[str, np.ndarray]:
        """The profile as arrays for ``numpy.savez`` (everything, bit for bit)."""
        out = {f"{prefix}{name}": np.asarray(getattr(self, name)) for name in _ARRAYS
               if getattr(self, name) is not None}
        meta = {"method": self.method, "grid": int(self.grid), "binding": list(self.binding),
                "switch_points": [p.as_dict() for p in self.switch_points],
                "info": _json_safe(self.info)}
        out[f"{prefix}meta"] = np.array(json.dumps(meta))
        return out

    @classmethod
    def from_arrays(cls, data: Any, prefix: str = "profile_") -> PathProfile:
        """The profile saved by :meth:`arrays` (from a mapping such as an ``NpzFile``),
        checked as a file must be (:func:`checked_arrays`): every array 1-D and finite,
        ``s`` strictly increasing, ``xa, xb >= 0``, its metadata of the types it saves."""
        fields, meta = checked_arrays(data, prefix)
        return cls(**fields, method=meta["method"], grid=meta["grid"],
                   switch_points=[SwitchPoint(**p) for p in meta["switch_points"]],
                   binding=list(meta["binding"]), info=meta["info"])

    @classmethod
    def piecewise_linear(cls, knots_s, knots_sdot) -> PathProfile:
        """A hand-made profile through ``(s_j, s'_j)`` knots, ``s'`` linear between them.

        On a linear piece ``x = s'^2`` is quadratic, so the cubic cells hold it exactly
        and ``s''_n = s'_n d s'_n / ds``.  Equal consecutive ``s_j`` make a jump of
        ``s'``; at the jump ``s''_n`` is the next piece's (the paper, Figure 2: "let the
        saturation do the work").
        """
        s = np.asarray(knots_s, dtype=float)
        v = np.asarray(knots_sdot, dtype=float)
        if s.ndim != 1 or s.shape != v.shape or s.size < 2:
            raise TimescaleError("a piecewise profile needs lists s and sdot of equal length >= 2")
        if np.any(np.diff(s) < 0) or np.any(v < 0) or not np.all(np.isfinite(np.r_[s, v])):
            raise TimescaleError(f"piecewise profile: s must be non-decreasing and sdot >= 0, "
                                 f"got s = {s.tolist()}, sdot = {v.tolist()}")
        piece = np.flatnonzero(np.diff(s) > 0)
        if piece.size == 0:
            raise TimescaleError(f"piecewise profile: s = {s.tolist()} spans no interval")
        a, b, va, vb = s[piece], s[piece + 1], v[piece], v[piece + 1]
        slope = (vb - va) / (b - a)
        return cls(np.concatenate([a, b[-1:]]), va**2, vb**2, 2 * va * slope, 2 * vb * slope,
                   method="hand-made", grid=int(piece.size))


def _binding(self: PathProfile) -> list[str]:
    value = self.__dict__.get("_binding", [])
    if callable(value):
        value = self.__dict__["_binding"] = list(value())
    return value


def _set_binding(self: PathProfile, value) -> None:
    self.__dict__["_binding"] = value


# (after the dataclass is made: its __init__ assigns ``binding`` through this property)
PathProfile.binding = property(_binding, _set_binding,
                               doc="per node of ``mvc_s``, the limit closest to active")


def checked_arrays(data: Any, prefix: str = "profile_") -> tuple[dict[str, np.ndarray],
                                                                  dict[str, Any]]:
    """The profile's arrays and metadata as :meth:`PathProfile.arrays` saved them, from a
    mapping read from a file, refused (:class:`TimescaleError`, naming the array, the index
    and the value) unless they are what a planner makes: ``s`` (M+1,) finite and strictly
    increasing; ``xa, xb, da, db`` (M,) finite, ``xa, xb >= 0`` (``s'^2``); ``mvc_s,
    mvc_x`` 1-D of one length, finite, ``mvc_s`` increasing; the metadata a JSON object
    with ``method`` (text), ``grid`` (an integer from 1 to the cells, the MVC's cells
    where it is saved), ``binding`` (texts), ``switch_points`` (objects of ``s,
    sdot, kind``) and ``info`` (an object)."""
    for name in ("s", "xa", "xb", "da", "db", "meta"):
        if f"{prefix}{name}" not in data:
            raise TimescaleError(f"no {prefix}{name} array: expected the profile's "
                                 f"{', '.join(prefix + a for a in _ARRAYS[:5])} and {prefix}meta")
    fields = {name: np.array(data[f"{prefix}{name}"]) for name in _ARRAYS
              if f"{prefix}{name}" in data}
    for name, arr in fields.items():
        if arr.dtype.kind not in "fiu" or arr.ndim != 1:
            raise TimescaleError(f"{prefix}{name} is a {arr.ndim}-D array of {arr.dtype}: "
                                 "expected a 1-D array of numbers")
        fields[name] = arr = arr.astype(float)
        bad = np.flatnonzero(~np.isfinite(arr))    # the MVC too: capped at MVC_X_CAP
        if bad.size:
            raise TimescaleError(f"{prefix}{name}[{bad[0]}] = {float(arr[bad[0]])!r}: expected "
                                 "finite numbers")
    M = fields["s"].size - 1
    for name in ("xa", "xb", "da", "db"):
        if fields[name].size != M:
            raise TimescaleError(f"{prefix}{name} holds {fields[name].size} values: expected "
                                 f"{M}, one per cell of {prefix}s ({M + 1} boundaries)")
    step = np.flatnonzero(~(np.diff(fields["s"]) > 0))
    if M < 1 or step.size:
        where = (f": {prefix}s[{step[0] + 1}] = {float(fields['s'][step[0] + 1])!r} after "
                 f"{float(fields['s'][step[0]])!r}") if step.size else f" ({M + 1} values)"
        raise TimescaleError(f"{prefix}s{where}: expected at least 2 cell boundaries, "
                             "increasing strictly")
    for name in ("xa", "xb"):
        neg = np.flatnonzero(fields[name] < 0)
        if neg.size:
            raise TimescaleError(f"{prefix}{name}[{neg[0]}] = {float(fields[name][neg[0]])!r}: "
                                 "expected s'^2 >= 0")
    if ("mvc_s" in fields) != ("mvc_x" in fields) or (
            "mvc_s" in fields and fields["mvc_s"].size != fields["mvc_x"].size):
        raise TimescaleError(f"{prefix}mvc_s and {prefix}mvc_x: expected both, of one length")
    if "mvc_s" in fields and not np.all(np.diff(fields["mvc_s"]) > 0):
        raise TimescaleError(f"{prefix}mvc_s: expected the planner's grid, increasing strictly")
    try:
        meta = json.loads(str(data[f"{prefix}meta"]))
    except (ValueError, RecursionError) as exc:
        raise TimescaleError(f"{prefix}meta is not JSON ({exc})") from None
    kinds = {"method": str, "grid": int, "binding": list, "switch_points": list, "info": dict}
    if not isinstance(meta, dict):
        raise TimescaleError(f"{prefix}meta is a JSON {type(meta).__name__}: expected an "
                             f"object with {', '.join(kinds)}")
    for key, kind in kinds.items():
        value = meta.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise TimescaleError(f"{prefix}meta {key} = {short_repr(value)}: expected a JSON "
                                 f"{'integer' if kind is int else kind.__name__}")
    cells = fields["mvc_s"].size - 1 if "mvc_s" in fields else None
    if not 1 <= meta["grid"] <= M or cells not in (None, meta["grid"]):
        raise TimescaleError(f"{prefix}meta grid = {meta['grid']}: expected the planner's "
                             "number of cells, from 1 to the profile's "
                             f"{M}" + ("" if cells is None else f" ({cells}: its MVC's)"))
    keys = {"s", "sdot", "kind"}
    for p in meta["switch_points"]:
        if not (isinstance(p, dict) and set(p) == keys and isinstance(p["kind"], str)
                and all(isinstance(p[k], (int, float)) for k in ("s", "sdot"))):
            raise TimescaleError(f"{prefix}meta switch point {short_repr(p)}: expected an "
                                 "object of s, sdot (numbers) and kind (text)")
    if not all(isinstance(b, str) for b in meta["binding"]):
        raise TimescaleError(f"{prefix}meta binding: expected a list of texts")
    return fields, meta


def short_repr(value: Any, width: int = 60) -> str:
    """``repr(value)``, cut to ``width`` characters (a message names a value, not a file)."""
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _json_safe(value: Any) -> Any:
    """``value`` with numpy scalars and arrays turned into plain Python (for JSON)."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
