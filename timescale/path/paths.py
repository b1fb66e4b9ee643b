"""Geometric paths ``q = f(s)``, ``s0 <= s <= sf``, as symbolic CasADi expressions.

A :class:`JointPath` holds ``f`` as an SX expression of the scalar path parameter
``s``; its first and second derivatives ``f'(s)``, ``f''(s)`` are exact
(CasADi differentiates the expression).  Two kinds ship:

* analytic paths by name, e.g. ``paper-ellipse`` (the paper's section 6:
  ``f1 = 0.4 (1 - cos s)``, ``f2 = 0.8 sin s``, ``s in [0, 2 pi]``);
* C2 cubic splines through joint-space waypoints (:func:`spline_path`),
  from an array or a CSV file (one row a waypoint, one column a joint),
  parameterised on ``[0, 1]``.
"""

from __future__ import annotations

import csv
import pathlib
from collections.abc import Callable, Sequence
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ..bounds import CSV_CELL_MAX_CHARS, CSV_MAX_COLUMNS, CSV_MAX_ROWS, WAYPOINT_MAX
from ..codegen.batch import BatchFunction, dense_function
from ..codegen.compile import c_identifier as _c_name
from ..codegen.compile import compile_function
from ..data import models_dir, read_text
from ..errors import PathError, TimescaleError
from ..tolerances import (
    COMPILE_PATH_ABOVE_POINTS,
    DUPLICATE_WAYPOINT_DISTANCE,
    PATH_LIMIT_CHECK_POINTS,
    POSITION_LIMIT_SLACK,
)
from .spline import cubic_coefficients, piece

Expression = Callable[[ca.SX], ca.SX]


class JointPath:
    """A joint-space path ``q = f(s)`` with exact derivatives.

    Args:
        name: a label (used in reports and generated-code names).
        expression: maps the SX scalar ``s`` to the SX column ``f(s)`` (n,).
        s0, sf: the parameter interval, ``s0 < sf``.
        breakpoints: interior values of ``s`` where a derivative of ``f`` may
            jump (spline knots); planners treat them as candidate switch points.
        waypoints: the waypoints the path was made from (K, n), if any.
        numeric: optional ``s (N,) -> (f, f', f'')`` each (N, n) in numpy, the same
            function as ``expression`` (a spline evaluates its own pieces); without
            it numbers come from CasADi.  The symbolic form is then built only when
            something symbolic asks for it.
        spline: a cubic spline's knots and coefficients, for code that takes the path
            as data (:mod:`timescale.simulation.loop_data`).
    """

    def __init__(
        self,
        name: str,
        expression: Expression,
        s0: float,
        sf: float,
        breakpoints: Sequence[float] = (),
        waypoints: np.ndarray | None = None,
        description: str = "",
        numeric: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
        spline: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        if not (np.isfinite(s0) and np.isfinite(sf) and s0 < sf):
            raise PathError(f"path {name!r}: interval [{s0}, {sf}] is not finite with s0 < sf")
        self.name = name
        self.s0, self.sf = float(s0), float(sf)
        self.breakpoints = np.asarray(sorted(b for b in breakpoints if s0 < b < sf), float)
        self.waypoints = None if waypoints is None else np.asarray(waypoints, float)
        self.description = description
        self._expression = expression
        self._numeric = numeric
        #: ``(knots (K+1,), coefficients (K, 4, n))`` of a cubic spline path, else None
        self.spline = spline
        self._compiled: BatchFunction | None = None
        self.dim = int(self(np.array([self.s0]))[0].shape[1])
        self._check_finite_and_moving()

    def __repr__(self) -> str:
        return f"JointPath({self.name!r}, dim={self.dim}, s in [{self.s0:g}, {self.sf:g}])"

    @cached_property
    def _symbols(self):
        s = ca.SX.sym("s")
        f = ca.vec(ca.SX(self._expression(s)))
        fd = ca.jacobian(f, s)
        fdd = ca.jacobian(fd, s)
        return s, f, fd, fdd

    @cached_property
    def function(self) -> ca.Function:
        """``s -> f, f', f''`` as a CasADi function (SX)."""
        s, f, fd, fdd = self._symbols
        return dense_function("path", [s], [f, fd, fdd], ["s"], ["q", "dq_ds", "d2q_ds2"])

    @cached_property
    def _vm(self) -> BatchFunction:
        return BatchFunction(self.function)

    def symbolic(self, s: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``f(s), f'(s), f''(s)`` as SX expressions of the given symbol ``s``."""
        s_own, f, fd, fdd = self._symbols
        return tuple(ca.substitute([f, fd, fdd], [s_own], [s]))

    def __call__(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``f, f', f''`` at ``s``: each (n,) for a scalar ``s``, (N, n) for N values."""
        s = np.asarray(s, dtype=float)
        if self._numeric is not None:
            values = self._numeric(s.reshape(-1))
            return tuple(v[0] for v in values) if s.ndim == 0 else values
        batch = self._vm if s.size < COMPILE_PATH_ABOVE_POINTS else self._compiled_batch()
        if s.ndim == 0:
            return batch(s.reshape(1))
        return batch(s.reshape(-1, 1))

    def _compiled_batch(self) -> BatchFunction:
        """The path compiled to C (cached on disk), for large batches."""
        if self._compiled is None:
            fn = ca.Function(f"path_{_c_name(self.name)}", [self._symbols[0]],
                             list(self.function.call([self._symbols[0]])),
                             ["s"], ["q", "dq_ds", "d2q_ds2"])
            self._compiled = BatchFunction(compile_function(fn))
        return self._compiled

    def grid(self, n_points: int) -> np.ndarray:
        """``n_points`` evenly spaced values of ``s`` from ``s0`` to ``sf``."""
        return np.linspace(self.s0, self.sf, n_points)

    @cached_property
    def length(self) -> float:
        """Joint-space arc length ``integral |f'(s)| ds`` (rad or m), by the trapezoidal rule."""
        s = self.grid(PATH_LIMIT_CHECK_POINTS)
        speed = np.linalg.norm(self(s)[1], axis=1)
        return float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s)))

    def _check_finite_and_moving(self) -> None:
        s = self.grid(PATH_LIMIT_CHECK_POINTS)
        values = self(s)
        for what, arr in zip(("f", "f'", "f''"), values):
            bad = ~np.isfinite(arr)
            if bad.any():
                k, j = np.argwhere(bad)[0]
                raise PathError(
                    f"path {self.name!r}: {what}(s) is {arr[k, j]} at s = {s[k]:.6g} "
                    f"(coordinate {j + 1}); expected finite values")
        if self.length <= DUPLICATE_WAYPOINT_DISTANCE:
            raise PathError(f"path {self.name!r} has zero length: f(s) does not move on "
                            f"[{self.s0:g}, {self.sf:g}]")

    def check_fits(self, robot: Any) -> None:
        """Raise :class:`PathError` unless the path fits the robot.

        Checks the dimension, the waypoints against the joint position limits,
        and the whole path on a fine grid (a spline can overshoot between waypoints).
        """
        if self.dim != robot.n:
            raise PathError(
                f"path {self.name!r} has {self.dim} coordinates but robot {robot.name!r} has "
                f"{robot.n} joints ({', '.join(robot.joint_names)})")
        lo = robot.limits.lower - POSITION_LIMIT_SLACK
        hi = robot.limits.upper + POSITION_LIMIT_SLACK
        if self.waypoints is not None:
            _check_rows_in_limits(self.waypoints, lo, hi, robot, f"path {self.name!r} waypoint")
        s = self.grid(PATH_LIMIT_CHECK_POINTS)
        q = self(s)[0]
        bad = (q < lo) | (q > hi)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise PathError(
                f"path {self.name!r} leaves the position limits of joint "
                f"{robot.joint_names[j]!r} at s = {s[k]:.6g}: q = {q[k, j]:.6g}, limits "
                f"[{robot.limits.lower[j]:.6g}, {robot.limits.upper[j]:.6g}]")


def _check_rows_in_limits(rows, lo, hi, robot, what) -> None:
    bad = (rows < lo) | (rows > hi)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise PathError(
            f"{what} {k + 1} has joint {robot.joint_names[j]!r} = {rows[k, j]:.6g}, outside "
            f"its limits [{robot.limits.lower[j]:.6g}, {robot.limits.upper[j]:.6g}]")


# -- analytic paths -------------------------------------------------------------
def paper_ellipse() -> JointPath:
    """The paper's path: ``f1 = 0.4 (1 - cos s)``, ``f2 = 0.8 sin s``, ``s in [0, 2 pi]``."""
    return JointPath(
        "paper-ellipse",
        lambda s: ca.vertcat(0.4 * (1 - ca.cos(s)), 0.8 * ca.sin(s)),
        0.0, 2 * np.pi,
        description="Dahl & Nielsen sec. 6: f1 = 0.4 (1 - cos s), f2 = 0.8 sin s",
    )


ANALYTIC_PATHS: dict[str, Callable[[], JointPath]] = {"paper-ellipse": paper_ellipse}


# -- splines -------------------------------------------------------------------
def spline_path(
    waypoints: np.ndarray | Sequence[Sequence[float]],
    *,
    name: str = "spline",
    parameterization: str = "chord",
    end_condition: str = "clamped",
    start_derivative: np.ndarray | None = None,
    end_derivative: np.ndarray | None = None,
) -> JointPath:
    """A C2 cubic spline through joint-space waypoints, parameterised on ``s in [0, 1]``.

    Args:
        waypoints: (K, n) array, one row a waypoint, K >= 2.
        parameterization: knot placement: ``"chord"`` (proportional to the
            joint-space distance between waypoints) or ``"uniform"``.
        end_condition: ``"clamped"`` (``f'`` given at the ends, default zero:
            the path starts and stops at rest) or ``"natural"`` (``f'' = 0``).
        start_derivative, end_derivative: ``df/ds`` (n,) at the ends, for clamped.

    Raises:
        PathError: fewer than 2 waypoints, NaN/inf, consecutive duplicates, bad option.
    """
    wp = _checked_waypoints(waypoints, name)
    K, n = wp.shape
    step = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    if parameterization == "chord":
        knots = np.concatenate([[0.0], np.cumsum(step)]) / step.sum()
    elif parameterization == "uniform":
        knots = np.linspace(0.0, 1.0, K)
    else:
        raise PathError(f"parameterization {parameterization!r}: expected 'chord' or 'uniform'")
    same = np.flatnonzero(np.diff(knots) <= 0)
    if same.size:  # a step lost in the sum of far larger ones: no interval to spline over
        k = same[0]
        raise PathError(f"path {name!r}: waypoints {k + 1} and {k + 2} are {step[k]:.3g} apart "
                        f"on a path {step.sum():.3g} long: too close to get an interval of "
                        "their own on s in [0, 1]; expected steps of more than 1e-16 of the "
                        "path's length", hint="remove one of the two waypoints")
    if end_condition not in ("clamped", "natural"):
        raise PathError(f"end_condition {end_condition!r}: expected 'clamped' or 'natural'")
    for what, d in (("start_derivative", start_derivative), ("end_derivative", end_derivative)):
        if d is not None and np.shape(d) != (n,):
            raise PathError(f"{what} has shape {np.shape(d)}, expected ({n},)")
    coef = cubic_coefficients(knots, wp, end_condition, start_derivative, end_derivative)

    def expression(s: ca.SX) -> ca.SX:
        # Select the interval's knot and coefficients first (constants: their
        # derivative is zero), then evaluate one polynomial in Horner form.
        start, c = ca.DM(knots[K - 2]), [ca.DM(coef[K - 2, i]) for i in range(4)]
        for k in range(K - 3, -1, -1):
            inside = s < knots[k + 1]
            start = ca.if_else(inside, knots[k], start)
            c = [ca.if_else(inside, ca.DM(coef[k, i]), c[i]) for i in range(4)]
        h = s - start
        return c[0] + h * (c[1] + h * (c[2] + h * c[3]))

    def numeric(s: np.ndarray):
        # the same pieces in numpy: the segment by binary search (the SX form's
        # ``s < knot`` tests pick the same one), Horner for f and its derivatives
        k = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, K - 2)
        return piece(*(coef[k, i] for i in range(4)), (s - knots[k])[:, None])

    return JointPath(name, expression, 0.0, 1.0, breakpoints=knots[1:-1], waypoints=wp,
                description=f"C2 cubic spline through {K} waypoints ({end_condition}, "
                            f"{parameterization} knots)", numeric=numeric,
                spline=(knots, coef))


def _checked_waypoints(waypoints: Any, name: str) -> np.ndarray:
    try:
        wp = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PathError(f"path {name!r}: waypoints are not a numeric array: {exc}") from exc
    if wp.ndim != 2:
        raise PathError(f"path {name!r}: waypoints have shape {wp.shape}, expected (K, n)")
    if wp.shape[0] < 2:
        raise PathError(f"path {name!r}: {wp.shape[0]} waypoint(s), expected at least 2")
    bad = ~np.isfinite(wp)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise PathError(f"path {name!r}: waypoint {k + 1}, joint {j + 1} is {wp[k, j]}, "
                        "expected a finite number")
    big = np.abs(wp) > WAYPOINT_MAX
    if big.any():
        k, j = np.argwhere(big)[0]
        raise PathError(f"path {name!r}: waypoint {k + 1}, joint {j + 1} is {wp[k, j]:g}, "
                        f"expected at most {WAYPOINT_MAX:g} in size (timescale.bounds."
                        "WAYPOINT_MAX)")
    step = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    dup = np.flatnonzero(step <= DUPLICATE_WAYPOINT_DISTANCE)
    if dup.size:
        k = dup[0]
        raise PathError(f"path {name!r}: waypoints {k + 1} and {k + 2} are the same point "
                        f"{wp[k].tolist()}; expected consecutive waypoints to differ")
    return wp


def read_waypoints_csv(path: str | pathlib.Path) -> np.ndarray:
    """Read waypoints from a CSV file: one row a waypoint, one column a joint.

    A first row is a header when none of its cells is a number (column names such
    as ``q1,q2``); any other row that is not numeric is an error naming the row and
    the cell (a typo in the first waypoint is not silently dropped as a header).
    Empty lines and lines starting with ``#`` are skipped.  The file is UTF-8 text
    (:func:`timescale.data.read_text`) of at most :data:`~timescale.bounds.CSV_MAX_ROWS`
    waypoints, :data:`~timescale.bounds.CSV_MAX_COLUMNS` columns and
    :data:`~timescale.bounds.CSV_CELL_MAX_CHARS` characters a cell, checked before any
    cell is parsed.

    Returns:
        the waypoints (K, n).
    """
    path = pathlib.Path(path)
    try:
        text = read_text(path, "waypoint file")
    except TimescaleError as exc:
        raise PathError(str(exc), hint=exc.hint or None) from None
    lines = [(k, ln) for k, ln in enumerate(text.splitlines(), start=1)
             if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) > CSV_MAX_ROWS + 1:  # + a header
        raise PathError(f"waypoint file {path.name} has {len(lines)} rows, more than "
                        f"{CSV_MAX_ROWS} waypoints (timescale.bounds.CSV_MAX_ROWS)",
                        hint="thin the waypoints out: the spline passes through each")
    rows = []
    for line, text_line in lines:
        pieces = text_line.split(",")  # bounds first, on the raw cells (numbers hold no comma)
        if len(pieces) > CSV_MAX_COLUMNS:
            raise PathError(f"waypoint file {path.name}: line {line} has {len(pieces)} columns, "
                            f"more than {CSV_MAX_COLUMNS} (timescale.bounds.CSV_MAX_COLUMNS)")
        long = next((c for c in pieces if len(c) > CSV_CELL_MAX_CHARS), None)
        if long is not None:
            raise PathError(f"waypoint file {path.name}: line {line} has a cell of "
                            f"{len(long)} characters ({long[:20]!r}...), more than "
                            f"{CSV_CELL_MAX_CHARS} (timescale.bounds.CSV_CELL_MAX_CHARS)")
        try:
            row = next(csv.reader([text_line]), [])
        except csv.Error as exc:
            raise PathError(f"waypoint file {path.name}: line {line} is not CSV: {exc}") from None
        if any(c.strip() for c in row):
            rows.append((line, row))
    header = bool(rows) and _header_row(rows[0][1])
    if header:
        rows = rows[1:]
    values, lines_of = [], []
    for i, (line, row) in enumerate(rows):
        bad = [c for c in row if not _is_number(c)]
        if bad:
            kind = ("mixes numbers and text (a header holds column names only)"
                    if i == 0 and not header else "is not numeric")
            shown = row if len(row) <= 12 else row[:12] + ["..."]
            raise PathError(f"waypoint file {path.name}: line {line} {shown} {kind}: "
                            f"{bad[0].strip()!r} is not a number")
        values.append([float(c) for c in row])
        lines_of.append(line)
    if len({len(r) for r in values}) > 1:
        widths = [len(r) for r in values]
        k = next(i for i, w in enumerate(widths) if w != widths[0])
        raise PathError(f"waypoint file {path.name}: line {lines_of[k]} has {widths[k]} "
                        f"columns, line {lines_of[0]} has {widths[0]}")
    if not values:
        raise PathError(f"waypoint file {path.name} has no waypoints")
    if len(values) > CSV_MAX_ROWS:
        raise PathError(f"waypoint file {path.name} has {len(values)} waypoints, more than "
                        f"{CSV_MAX_ROWS} (timescale.bounds.CSV_MAX_ROWS)",
                        hint="thin the waypoints out: the spline passes through each")
    return np.array(values)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _header_row(row: list[str]) -> bool:
    """Column names only: every cell non-empty text that is not a number."""
    return all(c.strip() and not _is_number(c) for c in row)


def path_names() -> list[str]:
    """Names :func:`load_path` accepts besides CSV file paths."""
    return list(ANALYTIC_PATHS) + sorted(p.stem for p in (models_dir() / "paths").glob("*.csv"))


def load_path(name_or_csv: str | pathlib.Path, **spline_options: Any) -> JointPath:
    """A path by name (``paper-ellipse``, or a CSV in ``models/paths/``) or from a CSV file.

    CSV paths are splined with :func:`spline_path` (options passed on).
    """
    key = str(name_or_csv)
    if key in ANALYTIC_PATHS:
        return ANALYTIC_PATHS[key]()
    shipped = models_dir() / "paths" / f"{key}.csv"
    file = shipped if shipped.is_file() else pathlib.Path(key)
    if file.is_file():
        name = file.stem if file is shipped else key
        return spline_path(read_waypoints_csv(file), name=name, **spline_options)
    raise PathError(f"unknown path {key!r}: expected one of {', '.join(path_names())} "
                    "or the path of a CSV file of waypoints")


#: the former name of :class:`JointPath` (it shadowed :class:`pathlib.Path`); kept so that
#: ``timescale.Path`` and ``from timescale.path.paths import Path`` go on working
Path = JointPath
