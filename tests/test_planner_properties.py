"""Property tests of the phase-plane planner over random robots, paths and limits.

Each example draws a robot (planar2, ur5, panda, kinova, xarm7), a C2 spline through
3-7 random waypoints inside the joint limits, a kind of limits (torque only; + the
URDF velocity limits; + random acceleration limits), a torque scale in [0.3, 2],
free or given end speeds (a natural spline, where ``f' != 0`` at the ends; speeds up to
1.2 times the one at which a joint reaches its velocity limit there) and a grid
(100 or 1000 cells), and checks what holds for every plan:

* no exception but :class:`~timescale.planning.phase_plane.InfeasiblePathError` (a "no
  plan exists") and :class:`~timescale.errors.PathError` for a spline that leaves the
  joint limits between its waypoints; no NaN anywhere;
* every refusal is justified by :func:`independent_verdict`, a check that shares nothing
  with the planner but the path ``f(s)``: Pinocchio's ``rnea`` and
  ``computeGeneralizedGravity`` on ``f(s)`` at 1001 points, the URDF limits, and the
  discrete controllable sets of the end speeds.  A refusal is justified when that check
  finds no motion even with every limit :data:`JUSTIFY_TIGHTER` of what the planner
  had (at rest no ``s''`` holds gravity within the torque limits somewhere on the path;
  an end speed above what the limits admit at that end; no speed from the start
  reaches the end speed); a refusal of a case the check finds feasible with 2 % tighter
  limits fails the test.  Conversely every planned case is feasible for the check with
  limits :data:`AGREE_LOOSER` of the planner's (so the check cannot justify refusals by
  refusing everything itself);
* at most :data:`MAX_REFUSED_FRACTION` of a run's examples are refused (above it the
  properties below are checked on too few plans);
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
from collections import Counter
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import hypothesis  # noqa: E402  (a test dependency: pip install ".[test]")
import numpy as np
import pinocchio as pin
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
#: a refusal is justified when the independent check finds no motion with every limit
#: (torque, velocity, acceleration) scaled by this: 2 % covers the two discretisations
#: (the planner's 100 or 1000 cells, the check's 1000 cells, each end of its sets to 1e-6)
JUSTIFY_TIGHTER = 0.98
#: a planned case must be feasible for the independent check with the limits x this
AGREE_LOOSER = 1.02
#: the largest fraction of a run's examples that may be refused (the ci profile refuses
#: none of its 18, 100 random examples 23; a planner that refuses more than this leaves
#: the properties checked on too few plans)
MAX_REFUSED_FRACTION = 0.4
#: the independent check's grid: cells along the path, speeds per cell (then refined)
CHECK_CELLS, CHECK_SPEEDS = 1000, 64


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


# -- the independent check of a refusal ---------------------------------------------------
def _pinocchio_rows(robot, path, limits: Limits, factor: float):
    """The limits along ``f(s)`` at CHECK_CELLS + 1 points from Pinocchio alone: rows
    ``lo <= A s'' + B s'^2 + C s' + D <= hi`` for the torques (``A = M f'``, ``B = M f'' +
    c(f, f')`` from ``rnea`` less gravity, ``C = D f'`` viscous, ``D = g`` from
    ``computeGeneralizedGravity``) and the accelerations, and the speed cap from the
    joint velocity limits; every limit times ``factor``."""
    model = robot.pinocchio_model
    data = model.createData()
    s = np.linspace(path.s0, path.sf, CHECK_CELLS + 1)
    q, dq, ddq = path(s)
    qp = robot.to_pinocchio_configuration(q)
    n = robot.n
    g, m, c = (np.empty((s.size, n)) for _ in range(3))
    zero = np.zeros(n)
    for k in range(s.size):
        g[k] = pin.computeGeneralizedGravity(model, data, qp[k])
        m[k] = pin.rnea(model, data, qp[k], zero, dq[k]) - g[k]
        c[k] = pin.rnea(model, data, qp[k], dq[k], ddq[k]) - g[k]
    blocks = [(m, c, robot.damping * dq, g, robot.torque_limits * limits.torque_scale)]
    if limits.acceleration is not None:
        blocks.append((dq, ddq, 0 * dq, 0 * dq, np.asarray(limits.acceleration, float)))
    A, B, C, D = (np.hstack([b[i] for b in blocks]) for i in range(4))
    hi = factor * np.concatenate([b[4] for b in blocks])
    vmax = factor * (robot.limits.velocity if limits.velocity else np.full(n, np.inf))
    with np.errstate(divide="ignore"):
        cap = np.min(np.where(np.isfinite(vmax), vmax / np.abs(dq), np.inf), axis=1)
    eps = 1e-9 * np.maximum(np.abs(A).max(axis=0), 1e-300)   # |A| below: no s'' in the row
    return s, (A, B, C, D), hi, eps, np.minimum(cap, 1e4), g


def _sddot_range(rows, hi, eps, v, k=slice(None)):
    """``s''`` bounds at speeds ``v`` (at point ``k``, or one speed per point) and
    whether any ``s''`` is admissible there."""
    A, B, C, D = (r[k] for r in rows)
    v = np.asarray(v, float)[..., None]
    rest = B * v**2 + C * v + D
    up, dn = hi - rest, -hi - rest
    pos, neg = A > eps, A < -eps
    safe = np.where(pos | neg, A, 1.0)
    upper = np.where(pos, up / safe, np.where(neg, dn / safe, np.inf)).min(axis=-1)
    lower = np.where(pos, dn / safe, np.where(neg, up / safe, -np.inf)).max(axis=-1)
    held = np.where(pos | neg, True, (dn <= 0) & (up >= 0)).all(axis=-1)
    return lower, upper, held & (lower <= upper)


def _edge(holds, inside: float, outside: float, rounds: int = 4) -> float:
    """The last value from ``inside`` (where ``holds``) towards ``outside`` (where not)
    that holds, by ``rounds`` grids of 32 points (to 32^-rounds of the gap)."""
    for _ in range(rounds):
        grid = np.linspace(inside, outside, 32)
        ok = holds(grid)
        k = int(np.argmin(ok)) if not ok.all() else grid.size
        if k == 0:   # (round-off at ``inside``)
            return inside
        inside, outside = grid[k - 1], grid[min(k, grid.size - 1)]
    return inside


def independent_verdict(robot, path, limits: Limits, factor: float = 1.0) -> str | None:
    """None if a motion along ``path`` exists with every limit times ``factor``, else
    why not - without the planner: Pinocchio's dynamics on ``f(s)``
    (:func:`_pinocchio_rows`), the admissible speed at each point by bisection, and the
    end speeds through the discrete controllable sets (``s''`` constant over each of
    CHECK_CELLS cells, ``x = s'^2`` stepping by ``2 h s''``; each point's set from
    CHECK_SPEEDS speeds and as many where the next point's set lands, its ends refined
    by :func:`_edge`)."""
    s, rows, hi, eps, cap, g = _pinocchio_rows(robot, path, limits, factor)
    held = _sddot_range(rows, hi, eps, np.zeros(s.size))[2]
    if not held.all():
        k = int(np.flatnonzero(~held)[0])
        ratio = np.abs(g[k]) / hi[:robot.n]
        j = int(np.argmax(ratio))
        return (f"at rest at s = {s[k]:.4g} no s'' keeps the torques within the limits "
                f"(gravity on {robot.joint_names[j]}: {ratio[j]:.3f} x its limit)")
    lo, top = np.zeros(s.size), cap.copy()
    capped = _sddot_range(rows, hi, eps, top)[2]
    for _ in range(50):
        mid = 0.5 * (lo + top)
        ok = _sddot_range(rows, hi, eps, mid)[2]
        lo, top = np.where(ok, mid, lo), np.where(ok, top, mid)
    mvc = np.where(capped, cap, lo)            # the highest admissible speed per point
    # an end is free where f' = 0 (any speed is rest) or the limits ask "max" there
    free = [bool(np.all(np.abs(rows[0][k]) <= eps)) or limits.free[i]
            for i, k in enumerate((0, -1))]
    v0, v1 = limits.start_speed, limits.end_speed
    for what, v, k, end_free in (("start", v0, 0, free[0]), ("end", v1, -1, free[1])):
        if not end_free and v > mvc[k]:
            return f"{what} speed {v:.4g} 1/s above the admissible {mvc[k]:.4g} at s = {s[k]:.4g}"
    h = np.diff(s)
    klo, khi = (0.0, mvc[-1] ** 2) if free[1] else (v1**2, v1**2)
    for k in range(s.size - 2, -1, -1):   # the speeds^2 at s_k that can reach the end
        def reaches(x, k=k, klo=klo, khi=khi):
            lower, upper, ok = _sddot_range(rows, hi, eps, np.sqrt(np.maximum(x, 0.0)), k)
            with np.errstate(invalid="ignore"):
                return ok & (x + 2 * h[k] * lower <= khi) & (x + 2 * h[k] * upper >= klo)

        # candidates: speeds up to the admissible one, and x about where one step from
        # the next point's set lands (that set may be narrower than the speeds' grid)
        top = mvc[k] ** 2
        edge = np.clip([klo, khi], 0.0, top)
        lo_e, up_e, _ = _sddot_range(rows, hi, eps, np.sqrt(edge), k)
        land = np.array([klo, khi]) - 2 * h[k] * np.nan_to_num(
            np.array([up_e[0], lo_e[1]]), posinf=0.0, neginf=0.0)
        pad = 0.05 * np.ptp(land) + 1e-9 * top
        x = np.unique(np.clip(np.concatenate([
            top * np.linspace(0.0, 1.0, CHECK_SPEEDS) ** 2,
            np.linspace(land.min() - pad, land.max() + pad, CHECK_SPEEDS)]), 0.0, top))
        ok = reaches(x)
        if not ok.any():
            return (f"from s = {s[k]:.4g} no speed reaches the end"
                    + ("" if free[1] else f" at {v1:.4g} 1/s"))
        i, j = np.flatnonzero(ok)[[0, -1]]
        # each end of the set, between the candidates on either side, to 1e-6 of them
        klo = x[i] if i == 0 else _edge(reaches, x[i], x[i - 1])
        khi = x[j] if j == x.size - 1 else _edge(reaches, x[j], x[j + 1])
    if not free[0] and not klo <= v0**2 <= khi:
        return (f"from the start speed {v0:.4g} 1/s the end is not reached (from s0: "
                f"{np.sqrt(klo):.4g} to {np.sqrt(khi):.4g} 1/s)")
    return None


def _refusal(case: Case, robot, path, limits: Limits, what: str) -> str:
    """A refusal, checked: raise AssertionError if the independent check finds a motion
    with limits JUSTIFY_TIGHTER of the planner's; else its kind, for the statistics."""
    why = independent_verdict(robot, path, limits, JUSTIFY_TIGHTER)
    assert why is not None, (f"{what} refused a case the independent check finds feasible "
                             f"with {1 - JUSTIFY_TIGHTER:.0%} tighter limits", case)
    _event(f"refused, justified: {why.split(' ')[0]} {why.split(' ')[1]}")
    return "refused"


def _end_speed_scale(robot, waypoints: np.ndarray) -> tuple[float, float]:
    """The path speed at each end of the natural spline through ``waypoints`` at which
    the first joint reaches its velocity limit (1/s; 1 where there is none): end speeds
    drawn as fractions of it are as often above the limits as the fraction says, not
    nearly always (speeds drawn in [0, 1.5] 1/s were: 47 % of 70 examples refused)."""
    try:
        fd = spline_path(waypoints, name="random", end_condition="natural")(
            np.array([0.0, 1.0]))[1]
    except PathError:
        return 1.0, 1.0
    vmax = robot.limits.velocity
    with np.errstate(divide="ignore"):
        scale = np.where(np.isfinite(vmax), vmax / np.abs(fd), np.inf).min(axis=1)
    return tuple(float(v) if np.isfinite(v) else 1.0 for v in scale)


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
        fractions = draw(st.lists(st.floats(0.0, 1.2), min_size=2, max_size=2))
        speeds = tuple(float(r * v) for r, v in zip(fractions, _end_speed_scale(robot, wp)))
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


def check_case(case: Case) -> str:
    """Plan ``case`` and check every property (raises AssertionError on a violation);
    returns the outcome: "planned", "refused" (a justified InfeasiblePathError) or
    "path error" (the spline leaves the joint limits, or two waypoints coincide)."""
    robot = case.robot_model()
    try:
        path = case.path()
        dynamics = project(robot, path)  # compiled once per robot (the path is data)
        result = plan(dynamics, limits=case.plan_limits(), grid=case.grid, check="pinocchio")
    except InfeasiblePathError:
        return _refusal(case, robot, path, case.plan_limits(), "the planner")
    except PathError as exc:
        if "position limits" in str(exc) or "outside its limits" in str(exc):
            _event("spline leaves the joint limits")
            return "path error"  # a spline that leaves the joint limits between waypoints
        if "same point" in str(exc):
            _event("two waypoints clipped to the same point")
            return "path error"  # the generator's clipping made a degenerate path
        raise
    _event(f"planned, relation {case.relation}")
    why = independent_verdict(robot, path, case.plan_limits(), AGREE_LOOSER)
    assert why is None, (f"planned, but the independent check finds no motion with "
                         f"{AGREE_LOOSER - 1:.0%} looser limits: {why}", case)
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
        except InfeasiblePathError:  # tighter limits may leave no plan: justified?
            _refusal(case, tighter, path, case.plan_limits(), "the tightened plan")
            return "planned"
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
    return "planned"


def test_planner_properties():
    """Every example's properties (:func:`check_case`), and at most
    MAX_REFUSED_FRACTION of them refused."""
    outcomes = Counter()

    @given(cases())
    def run(case):
        outcomes[check_case(case)] += 1

    run()
    total = sum(outcomes.values())
    print(f"{total} examples: {dict(outcomes)}")
    assert total > 0 and outcomes["refused"] <= MAX_REFUSED_FRACTION * total, outcomes


#: refusals of each kind, each justified by the independent check's own reason: gravity
#: (the shoulder needs 15.9 N m at rest, 1.32 x its limit 12), an end speed above the
#: joint velocity limit there (4.8 against 4.42 1/s), an end speed that cannot be reached
#: from rest (the planner: at most 2.95 1/s; the check: a start of at least 1.97 1/s
#: reaches 3.5), and a start speed too high to brake to rest (the planner: at most 7.33
#: 1/s; the check: 7.29 with 2 % tighter limits, 7.37 with 2 % looser)
SHORT = [[0.0, 0.0], [0.3, 0.2], [0.6, 0.15]]
REFUSALS = {
    "gravity": Case("planar2", [[0.0, 0.0], [0.6, 0.4], [1.2, 0.3]], torque_scale=0.3),
    "end speed above the limits": Case("planar2", SHORT, limits="velocity",
                                       end_condition="natural", end_speed=4.8),
    "end speed out of reach": Case("planar2", SHORT, limits="velocity", torque_scale=0.5,
                                   end_condition="natural", end_speed=3.5),
    "start speed too high": Case("planar2", SHORT, torque_scale=0.5, end_condition="natural",
                                 start_speed=9.0),
}


@pytest.mark.parametrize("name", REFUSALS)
def test_justified_refusals(name):
    """The planner refuses each, and the independent check agrees (check_case)."""
    assert check_case(REFUSALS[name]) == "refused"


def test_an_unjustified_refusal_fails(monkeypatch):
    """A planner that refuses a feasible path fails check_case (the mutation
    'plan() raises InfeasiblePathError' used to pass the whole suite)."""
    def refuses(*args, **kwargs):
        raise InfeasiblePathError("refused by a broken planner")

    feasible = Case("planar2", SHORT, limits="velocity", end_condition="natural",
                    start_speed=5.0)   # planned in 0.25 s; the check finds it feasible
    assert check_case(feasible) == "planned"
    monkeypatch.setitem(check_case.__globals__, "plan", refuses)
    with pytest.raises(AssertionError, match="refused a case the independent check finds"):
        check_case(feasible)


def _frozen() -> list[dict]:
    return json.loads(REGRESSIONS.read_text()) if REGRESSIONS.is_file() else []


@pytest.mark.parametrize("entry", _frozen(), ids=lambda e: e.get("note", "")[:40])
def test_frozen_regressions(entry):
    """Cases the property test found once, replayed exactly."""
    check_case(Case(**entry))
