"""What a plan evaluates: each point's rows once, the re-check only what the certificate
did not check, the binding labels only when read."""

from __future__ import annotations

import numpy as np
import pytest

from timescale import load_path, load_robot, project
from timescale.planning import assembly
from timescale.planning.constraints import ConstraintRows, Limits, PathConstraints
from timescale.planning.planner import plan
from timescale.projection import PathSample

FIELDS = ("s", "A", "B", "C", "D", "lo", "hi", "x_velocity", "velocity_binding",
          "x_velocity_joints", "x_velocity_free", "x_velocity_slope")


def _logged(dynamics):
    """``dynamics`` with every ``s`` its ``sample`` evaluates recorded (a list of arrays)."""
    seen = []
    sample = dynamics.sample

    def logged(s):
        seen.append(np.atleast_1d(np.asarray(s, float)).ravel().copy())
        return sample(s)
    dynamics.sample = logged
    return seen


@pytest.mark.parametrize("robot, path, limits", [
    ("ur5", "ur5-demo", Limits()),
    ("panda", "panda-demo", Limits(acceleration=[10] * 7)),
    ("lab2", "paper-ellipse", Limits()),
])
def test_a_plan_evaluates_each_point_once(robot, path, limits):
    """No value of ``s`` is projected twice in a plan (the certification's extra points
    that coincide with its sub-points, the zero-inertia grids, the rounds' crossings), and
    the rows it reads are those at each point (the next test)."""
    dynamics = project(load_robot(robot), load_path(path))
    seen = _logged(dynamics)
    result = plan(dynamics, None, limits)
    s = np.concatenate(seen)
    assert np.unique(s).size == s.size, f"{s.size - np.unique(s).size} of {s.size} again"
    assert result.check.max_ratio <= 1 + 1e-6


def _direct(constraints: PathConstraints, s: np.ndarray) -> ConstraintRows:
    return constraints.rows_from_sample(constraints.dynamics.sample(s))


@pytest.mark.parametrize("max_bytes", [256 * 2**20, 40_000, 0])
def test_rows_from_the_memo_are_the_rows_at_those_points(max_bytes):
    """Rows at any ``s`` - unsorted, repeated, partly evaluated before, after the memo
    started afresh (a small bound) or kept nothing (0) - equal, bit for bit, the rows
    evaluated at those ``s`` directly; the memo's own arrays cannot be written."""
    robot = load_robot("ur5", damping=1.0)
    constraints = PathConstraints(project(robot, load_path("ur5-demo")),
                                  Limits(acceleration=[12] * 6))
    constraints._memo.max_bytes = max_bytes
    rng = np.random.default_rng(3)
    grid = np.linspace(0.0, 1.0, 201)
    batches = [grid, rng.permutation(grid)[:50], np.concatenate([grid[::7], rng.uniform(
        0, 1, 30), grid[::7]]), rng.uniform(0, 1, 300), grid[::3][::-1]]
    for s in batches:
        got, want = constraints.rows(s), _direct(constraints, s)
        for f in FIELDS:
            assert np.array_equal(getattr(got, f), getattr(want, f)), f
        kept, idx = constraints.rows_index(s)
        assert np.array_equal(kept.s[idx], s) and np.array_equal(kept.A[idx], want.A)
    if max_bytes:
        kept, _ = constraints.rows_index(grid[:3])
        with pytest.raises(ValueError, match="read-only"):
            kept.A[0, 0] = 1.0
    with pytest.raises(Exception, match="at least one value"):
        constraints.rows(np.empty(0))


def test_plan_rechecks_every_cell_and_node_only():
    """A phase-plane plan's re-check reads every profile cell at its five own points and
    every node from both sides, and no uniform grid: 7 points a cell, plus 2."""
    result = plan(load_robot("lab2"), load_path("paper-ellipse"))
    cells = result.profile.cells
    assert result.check.points == 5 * cells + 2 * (cells + 1)


def test_the_recheck_finds_a_model_wrong_on_a_stretch_of_the_path():
    """The re-check is independent of the planner's rows: a planner whose projected
    dynamics understate the torques by 30 % on 1 % of the path (its rows wrong there,
    the robot's own inverse dynamics not) is found out by plan()'s reduced re-check, at
    that stretch, and warned of."""
    dynamics = project(load_robot("lab2"), load_path("paper-ellipse"))
    lo, hi = 0.4 * 2 * np.pi, 0.41 * 2 * np.pi
    sample = dynamics.sample

    def wrong(s):
        p = sample(s)
        k = np.where((p.s >= lo) & (p.s <= hi), 0.7, 1.0)[:, None]
        return PathSample(p.s, p.q, p.dq, p.ddq, *(k * a for a in (p.a1, p.a2, p.a3, p.a4)))
    dynamics.sample = wrong
    result = plan(dynamics, None, Limits(velocity=False))
    assert result.check.max_torque_ratio > 1.1
    assert lo <= result.check.worst_torque_s <= hi
    assert any("dense re-check" in w for w in result.warnings)


def test_binding_labels_are_computed_when_read(monkeypatch):
    """The rounds of a plan do not label their nodes: the labels are computed once, when
    the final profile's ``binding`` is read, one per node, each a row's or a speed
    limit's label with its side."""
    calls = []
    labels = assembly.binding_labels

    def counted(*args):
        calls.append(1)
        return labels(*args)
    monkeypatch.setattr(assembly, "binding_labels", counted)
    result = plan(load_robot("ur5"), load_path("ur5-demo"))
    assert calls == []
    binding = result.profile.binding
    assert calls == [1] and result.profile.binding is binding and calls == [1]
    assert len(binding) == result.profile.mvc_s.size
    names = {f"{lab} {side}" for lab in result.constraints.labels
             for side in ("upper", "lower")} | {
        f"{lab} upper" for lab in result.constraints.velocity_labels}
    assert set(binding) <= names and len(set(binding)) > 1
