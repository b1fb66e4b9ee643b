"""Shared fixtures.  The compiled-function cache goes to a fresh folder per test run
(shared by the workers of ``pytest -n N``), so every run exercises code generation and
compilation from scratch; the notice a
compilation prints on stderr is off (TIMESCALE_COMPILE_NOTICE=0: the checks of one-line
errors must not depend on what an earlier test compiled; tests/test_cache_faults.py turns
it on where it checks it)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

# the toppra comparison lives with the benchmarks (not part of the package)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
# `python -m timescale` in a test's subprocess, run from the source tree, would import
# ./timescale (no built planner core there) instead of the installed package the suite
# tests: Python 3.11's safe path leaves the current folder off sys.path
os.environ["PYTHONSAFEPATH"] = "1"


@pytest.fixture(scope="session", autouse=True)
def _fresh_cache(tmp_path_factory):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # pytest -n N: the workers share one fresh folder (the run's own temporary
        # folder), as concurrent processes of users do; the cache's lock builds each
        # library once
        folder = tmp_path_factory.getbasetemp().parent / "timescale-cache"
        folder.mkdir(mode=0o700, exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("timescale-cache")
    old = os.environ.get("TIMESCALE_CACHE_DIR")
    os.environ["TIMESCALE_CACHE_DIR"] = str(folder)
    os.environ.setdefault("TIMESCALE_COMPILE_NOTICE", "0")
    yield folder
    if old is None:
        os.environ.pop("TIMESCALE_CACHE_DIR", None)
    else:
        os.environ["TIMESCALE_CACHE_DIR"] = old


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def random_states(robot, rng, count):
    """Random (q, v, a, tau), each (count, n).

    Scaling: q uniform within the position limits ([-pi, pi] where a joint has
    none), v uniform in +-velocity limit (+-pi where none), a uniform in
    +-10 (rad/s^2 or m/s^2), tau uniform in +-torque limit.
    """
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    vmax = np.where(np.isfinite(robot.limits.velocity), robot.limits.velocity, np.pi)
    n = robot.n
    q = rng.uniform(lo, hi, (count, n))
    v = rng.uniform(-vmax, vmax, (count, n))
    a = rng.uniform(-10, 10, (count, n))
    tau = rng.uniform(-robot.torque_limits, robot.torque_limits, (count, n))
    return q, v, a, tau


@pytest.fixture(scope="module")
def client():
    """A Dask client of a LocalCluster of two worker processes, for the sweep tests (its
    HTTP server on any free port of this machine, as the sweep's own)."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address="127.0.0.1:0", silence_logs=40)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()
