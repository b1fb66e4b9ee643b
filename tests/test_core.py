"""The planner core (timescale/planning/core.h and its C sources, built at install).

* The maximum velocity curve in C against a brute-force reference written here: the
  first ``s'`` at which the rows' ``s''`` interval ``[max lower, min upper]`` closes (or
  a row that bounds ``s'`` alone fails), found by scanning ``s'`` and bisecting, on
  random rows with zero-inertia rows (``A = 0`` exactly, and ``|A| <= eps``), friction,
  speed caps, and points infeasible at rest (``-1``).
* The header is the one declaration: every exported ``ts_`` function of the sources is
  in it and in the built library, as the loader declared it.
* Installing without a C compiler stops with a message that says so.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from timescale.planning import core
from timescale.planning.constraints import ConstraintRows
from timescale.planning.phase_sweeps import max_velocity_curve
from timescale.tolerances import MVC_X_CAP

REPO = Path(__file__).resolve().parents[1]
EPS = 1e-9


def _feasible(A, B, C, D, lo, hi, z):
    """Whether some s'' satisfies every row at ``s' = z`` (rows (R,), z (M,)) -> (M,)."""
    rest = B[None] * z[:, None] ** 2 + C[None] * z[:, None] + D[None]
    moving = np.abs(A) > EPS
    a = np.where(moving, A, 1.0)[None]
    ends = np.stack([(lo[None] - rest) / a, (hi[None] - rest) / a])
    lower = np.where(moving[None], ends.min(axis=0), -np.inf).max(axis=1)
    upper = np.where(moving[None], ends.max(axis=0), np.inf).min(axis=1)
    static = np.where(moving[None], True, (lo[None] <= rest) & (rest <= hi[None])).all(axis=1)
    return (lower <= upper) & static


def _reference(A, B, C, D, lo, hi, x_velocity) -> float:
    """The first s'^2 from rest where the rows stop being feasible (scan, then bisect),
    capped by x_velocity and MVC_X_CAP; -1 where rest itself is infeasible."""
    if not _feasible(A, B, C, D, lo, hi, np.zeros(1))[0]:
        return -1.0
    top = np.sqrt(MVC_X_CAP)
    z = np.concatenate([[0.0], np.geomspace(1e-4, top, 40001)])
    ok = _feasible(A, B, C, D, lo, hi, z)
    if ok.all():
        return min(top ** 2, x_velocity)
    bad = int(np.argmin(ok))
    a, b = z[bad - 1], z[bad]
    for _ in range(200):
        m = 0.5 * (a + b)
        if _feasible(A, B, C, D, lo, hi, np.array([m]))[0]:
            a = m
        else:
            b = m
    return min(a * a, x_velocity)


def _random_rows(rng, points: int):
    """Rows shaped like a robot's: R = 2..14 rows per draw, A of either sign with some
    exact zeros and some below eps, friction C, a few speed caps, a few points infeasible
    at rest (a static row outside its box, or two rows whose boxes at rest are apart)."""
    out = []
    for _ in range(points):
        R = int(rng.integers(2, 15))
        A = rng.uniform(-2.0, 2.0, R)
        A[rng.random(R) < 0.2] = 0.0
        A[rng.random(R) < 0.05] = 0.5 * EPS
        B = rng.uniform(-1.0, 1.0, R)
        C = rng.uniform(-0.3, 0.3, R) * (rng.random() < 0.5)
        D = rng.uniform(-0.6, 0.6, R)
        hi = rng.uniform(1.0, 3.0, R)
        lo = -rng.uniform(1.0, 3.0, R)
        if rng.random() < 0.1:
            D[0], A[0] = 1.2 * hi[0], 0.0
        xv = np.inf if rng.random() < 0.7 else rng.uniform(0.01, 4.0)
        out.append((A, B, C, D, lo, hi, xv))
    return out


def _mvc(points) -> np.ndarray:
    """The core's MVC at each point (one point per call: a grid's boxes are per row)."""
    out = []
    for A, B, C, D, lo, hi, xv in points:
        rows = ConstraintRows(np.zeros(1), A[None], B[None], C[None], D[None], lo, hi,
                              np.array([xv]))
        out.append(max_velocity_curve(rows, np.full(A.size, EPS))[0])
    return np.array(out)


def test_mvc_equals_a_brute_force_scan_of_the_row_intervals():
    rng = np.random.default_rng(20261222)
    points = _random_rows(rng, 400)
    got = _mvc(points)
    want = np.array([_reference(*p) for p in points])
    infeasible = want < 0
    assert 10 < infeasible.sum() < 200 and (want > 0).sum() > 200   # both kinds drawn
    np.testing.assert_array_equal(got[infeasible], -1.0)
    np.testing.assert_allclose(got[~infeasible], want[~infeasible], rtol=1e-9)
    capped = [p[6] < np.inf for p in points]
    assert np.any(got[capped] == np.array([p[6] for p in points])[capped])  # a cap binds


def test_mvc_of_a_zero_inertia_row_is_its_speed_bound():
    """A row with A = 0 exactly bounds s' alone: lo <= B s'^2 + D <= hi gives
    s'^2 = (hi - D) / B (a closed form), whatever the other rows allow."""
    A = np.array([[0.0, 1.0]])
    B, C, D = np.array([[2.0, 0.0]]), np.zeros((1, 2)), np.array([[0.5, 0.0]])
    lo, hi = np.array([-1.0, -1.0]), np.array([1.5, 1.0])
    rows = ConstraintRows(np.zeros(1), A, B, C, D, lo, hi, np.array([np.inf]))
    assert max_velocity_curve(rows, np.full(2, EPS))[0] == pytest.approx(0.5, rel=1e-15)
    D[0, 0] = 2.0                                   # outside its box at rest: no motion
    rows = ConstraintRows(np.zeros(1), A, B, C, D, lo, hi, np.array([np.inf]))
    assert max_velocity_curve(rows, np.full(2, EPS))[0] == -1.0


def test_every_core_function_is_declared_once_in_the_header_and_built():
    header = (core.HERE / core.HEADER).read_text()
    defined = set()
    for name in core.SOURCES:
        text = re.sub(r"/\*.*?\*/", "", (core.HERE / name).read_text(), flags=re.S)
        defined |= set(re.findall(r"^(?:int|void|double)\s+(ts_\w+)\s*\(", text, re.M))
    _, protos = core.parse_header(header)
    assert defined == set(protos), (defined, set(protos))
    lib = core.library()
    for name, (restype, argtypes) in protos.items():
        fn = getattr(lib, name)
        assert fn.argtypes == argtypes and fn.restype == restype
    assert core.library_path().parent == Path(core.__file__).resolve().parent


def test_install_without_a_c_compiler_says_so(tmp_path):
    """setup.py's build of the core, with CC naming no program: it stops with the
    message (not a traceback from the compiler's spawn)."""
    tree = tmp_path / "src"
    (tree / "timescale" / "planning").mkdir(parents=True)
    shutil.copy(REPO / "setup.py", tree)
    for name in (core.HEADER, *core.SOURCES):
        shutil.copy(core.HERE / name, tree / "timescale" / "planning" / name)
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"))
    result = subprocess.run([sys.executable, "setup.py", "-q", "build_ext"], cwd=tree,
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode != 0
    assert "timescale needs a C compiler to build its planner core" in result.stderr
    assert "no-such-cc" in result.stderr and "apt install gcc" in result.stderr
    assert "Traceback" not in result.stderr
