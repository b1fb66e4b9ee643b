"""Property tests of the phase-plane planner over random robots, paths and limits.

Each example draws a robot (planar2, ur5, panda, kinova, xarm7), a C2 spline through
3-7 random waypoints inside the joint limits, a kind of limits (torque only; + the
URDF velocity limits; + random acceleration limits), a torque scale in [0.3, 2],
free or given end speeds (a natural spline, where ``f' != 0`` at the ends) and a grid
(100 or 1000 cells), and checks what holds for every plan:

* no exception but :class:`~timescale.planning.phase_plane.InfeasiblePathError` (a correct "no
  plan exists") and :class:`~timescale.errors.PathError` for a spline that leaves the
  joint limits between its waypoints - a refusal of a feasible path
  (``NotAdmissibleError``) fails the test; no NaN anywhere;
* the independent dense re-check (Pinocchio on the exported trajectory, both sides of
  every node) finds every limit ratio <= 1 + 1e-6;
* the plan is never faster than the optimum: not below toppra's time extrapolated in N
  (toppra with its constant-acceleration parametriser converges as 1/N from above;
  2 T(2N) - T(N), the lowest of N = 1000, 2000, 4000) by more than 0.05 %;
* one metamorphic relation, drawn per example: tightening a torque limit by 10 % never
  lowers T (below what the base plan reports it lost to backing off); scaling torques,
  inertias and friction by 1e-3 or 1e3 leaves T unchanged (1e-9); with gravity and
  friction off, torque limits x lambda give T / sqrt(lambda) (1e-9).

Profiles: ``HYPOTHESIS_PROFILE=ci`` (the default, 18 examples, about 40 s) and
``HYPOTHESIS_PROFILE=long`` (400 examples, about 10 minutes) for local runs:

    HYPOTHESIS_PROFILE=long pytest tests/test_planner_properties.py -q

A failure found here is frozen, waypoints logged with ``.tolist()``, in
``tests/data/planner_regressions.json`` and replayed by :func:`test_frozen_regressions`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import hypothesis  # noqa: E402  (a test dependency: pip install ".[test]")
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from timescale import TimescaleError, load_robot, spline_path
from timescale.errors import PathError
from timescale.planning.constraints import Limits
from timescale.planning.phase_plane import InfeasiblePathError
from timescale.planning.planner import plan
from timescale.projection import project

settings.register_profile("ci", max_examples=18, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow], print_blob=True)
settings.register_profile("long", max_examples=400, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow], print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

ROBOTS = ("planar2", "ur5", "panda", "kinova", "xarm7")
REGRESSIONS = Path(__file__).parent / "data" / "planner_regressions.json"
DENSE = 1 + 1e-6


@cache
def _robot(name: str, friction: bool):
    robot = load_robot(name)
    return robot if friction else robot.with_friction(0.0)


@dataclass
class Case:
    """One planning problem, JSON-serialisable (the form frozen regressions take)."""

    robot: str
    waypoints: list
    limits: str = "torque"                 # "torque", "velocity", "acceleration"
    torque_scale: float = 1.0
    acceleration: list | None = None
    end_condition: str = "clamped"
    start_speed: float = 0.0
    end_speed: float = 0.0
    grid: int = 1000
    friction: bool = False
    relation: str = "none"                 # metamorphic relation checked
    note: str = field(default="")

    def robot_model(self):
        return _robot(self.robot, self.friction)

    def path(self):
        return spline_path(np.array(self.waypoints), name="random",
                           end_condition=self.end_condition)

    def plan_limits(self, torque_scale: float | None = None) -> Limits:
        return Limits(torque_scale=self.torque_scale if torque_scale is None else torque_scale,
                      velocity=self.limits != "torque",
                      acceleration=self.acceleration if self.limits == "acceleration" else None,
                      start_speed=self.start_speed, end_speed=self.end_speed)


def _joint_box(robot):
    lo = np.where(np.isfinite(robot.limits.lower), robot.limits.lower, -np.pi)
    hi = np.where(np.isfinite(robot.limits.upper), robot.limits.upper, np.pi)
    return lo, hi


@st.composite
def cases(draw) -> Case:
    name = draw(st.sampled_from(ROBOTS))
    robot = _robot(name, False)
    lo, hi = _joint_box(robot)
    k = draw(st.integers(3, 7))
    unit = st.floats(0.0, 1.0, allow_nan=False)
    centre = np.array(draw(st.lists(unit, min_size=robot.n, max_size=robot.n)))
    offsets = np.array(draw(st.lists(st.lists(unit, min_size=robot.n, max_size=robot.n),
                                     min_size=k, max_size=k)))
    # waypoints around a centre in the middle of the range, inside 80 % of it
    mid, span = 0.5 * (lo + hi), hi - lo
    wp = mid + span * (0.4 * (centre - 0.5) + 0.45 * (offsets - 0.5))
    # (plus a ramp of 5 % of the range along the path, so that no two waypoints
    # coincide when hypothesis draws equal offsets)
    wp = wp + span * 0.05 * (np.arange(k)[:, None] / (k - 1) - 0.5)
    wp = np.clip(wp, lo + 0.05 * span, hi - 0.05 * span)
    kind = draw(st.sampled_from(["torque", "velocity", "acceleration"]))
    acc = None
    if kind == "acceleration":
        acc = draw(st.lists(st.floats(3.0, 30.0), min_size=robot.n, max_size=robot.n))
    end_condition = draw(st.sampled_from(["clamped", "natural"]))
    speeds = (0.0, 0.0)
    if end_condition == "natural":
        speeds = tuple(draw(st.lists(st.floats(0.0, 1.5), min_size=2, max_size=2)))
    return Case(robot=name, waypoints=wp.tolist(), limits=kind,
                torque_scale=draw(st.floats(0.3, 2.0)), acceleration=acc,
                end_condition=end_condition, start_speed=speeds[0], end_speed=speeds[1],
                grid=draw(st.sampled_from([100, 1000])), friction=draw(st.booleans()),
                relation=draw(st.sampled_from(["tighten", "units", "sqrt"])))


def _toppra_optimum(case: Case, dynamics) -> float:
    """toppra's time at N = 1000, 2000, 4000, 8000, extrapolated to N -> infinity as 1/N:
    the lowest of ``2 T(2N) - T(N)`` for the three pairs.  (Where toppra is not yet in its
    1/N regime, e.g. a spline with two close waypoints, the first pair alone lands above
    the optimum: planar2, 0.71456 s, while toppra itself still reads 0.71420 s at
    N = 16000 and the optimum is about 0.71400 s.)"""
    from toppra_reference import solve_toppra

    robot, path = dynamics.robot, dynamics.path
    limits = case.plan_limits()
    t = [solve_toppra(robot, path, limits, grid=n,
                      parametrizer="ParametrizeConstAccel").traversal_time
         for n in (1000, 2000, 4000, 8000)]
    return min(2 * t[k + 1] - t[k] for k in range(3))


def _event(text: str) -> None:
    """Count the outcome in hypothesis' statistics (outside a hypothesis test: nothing)."""
    try:
        hypothesis.event(text)
    except hypothesis.errors.InvalidArgument:
        pass


def check_case(case: Case) -> None:
    """Plan ``case`` and check every property (raises AssertionError on a violation)."""
    robot = case.robot_model()
    try:
        path = case.path()
        dynamics = project(robot, path)  # compiled once per robot (the path is data)
        result = plan(dynamics, limits=case.plan_limits(), grid=case.grid, check="pinocchio")
    except InfeasiblePathError:
        _event("no plan exists (InfeasiblePathError)")
        return  # ours, and a correct answer: e.g. an end speed the limits cannot reach
    except PathError as exc:
        if "position limits" in str(exc) or "outside its limits" in str(exc):
            _event("spline leaves the joint limits")
            return  # a spline that leaves the joint limits between waypoints
        if "same point" in str(exc):
            _event("two waypoints clipped to the same point")
            return  # the generator's clipping made a degenerate path
        raise
    _event(f"planned, relation {case.relation}")
    prof = result.profile
    for name in ("s", "xa", "xb", "da", "db", "t"):
        assert np.all(np.isfinite(getattr(prof, name))), name
    smp = result.trajectory.sample(np.linspace(0.0, result.traversal_time, 50))
    assert all(np.all(np.isfinite(getattr(smp, f))) for f in ("s", "q", "qd", "qdd", "tau"))
    check = result.check
    assert check.max_ratio <= DENSE, (check, prof.info.get("backoff"))
    T = result.traversal_time
    if not case.friction and case.start_speed == 0 and case.end_speed == 0:
        try:
            optimum = _toppra_optimum(case, dynamics)
        except TimescaleError:  # toppra found no parameterisation: nothing to compare
            _event("toppra found no parameterisation (ours did)")
        else:
            assert T >= optimum * (1 - 5e-4), (T, optimum)
    if case.relation == "tighten":
        j = int(np.argmax(np.abs(result.trajectory.at_s(prof.s).tau).max(axis=0)
                          / result.constraints.torque_max))
        tighter = robot.with_torque_limits(
            {robot.joint_names[j]: 0.9 * robot.torque_limits[j]})
        try:
            t2 = plan(project(tighter, path, compiled=False), limits=case.plan_limits(),
                      grid=case.grid).traversal_time
        except InfeasiblePathError:
            return  # tighter limits may leave no plan: "never faster" holds trivially
        # (the base plan may have lost time backing off where its cells could not follow
        # the optimum: what the tighter plan may not beat is the base plan less that loss)
        lost = max(result.profile.info["backoff"]["relative_time_cost"], 0.0)
        assert t2 >= T / (1 + lost) * (1 - 1e-6), (T, t2, lost)
    elif case.relation == "units":
        for lam in (1e-3, 1e3):
            scaled = (robot.with_scaled_inertia(lam).with_friction(robot.damping * lam)
                      .with_torque_limits(robot.torque_limits * lam))
            t2 = plan(project(scaled, path, compiled=False), limits=case.plan_limits(),
                      grid=case.grid).traversal_time
            assert t2 == pytest.approx(T, rel=1e-9), (lam, T, t2)
    elif case.relation == "sqrt":
        free = robot.with_gravity([0.0, 0.0, 0.0]).with_friction(0.0)
        base_limits = Limits(torque_scale=case.torque_scale, velocity=False)
        dyn = project(free, path, compiled=False)
        t1 = plan(dyn, limits=base_limits, grid=case.grid).traversal_time
        for lam in (0.25, 4.0):
            t2 = plan(dyn, limits=Limits(torque_scale=case.torque_scale * lam, velocity=False),
                      grid=case.grid).traversal_time
            assert t2 == pytest.approx(t1 / np.sqrt(lam), rel=1e-9), (lam, t1, t2)


@given(cases())
def test_planner_properties(case):
    check_case(case)


def _frozen() -> list[dict]:
    return json.loads(REGRESSIONS.read_text()) if REGRESSIONS.is_file() else []


@pytest.mark.parametrize("entry", _frozen(), ids=lambda e: e.get("note", "")[:40])
def test_frozen_regressions(entry):
    """Cases the property test found once, replayed exactly."""
    check_case(Case(**entry))
