"""Free ends (issue 22 item 0): ``Limits(start_speed="max")`` / ``end_speed="max"`` leave or
arrive as fast as the limits allow, as toppra's free end does, so that a user no longer
finds the limit curve's value by bisection.  Held against what that user would do (the
best of fixed end speeds, each planned), against direct collocation with a free end (an
independent method), and on the exported motion through Pinocchio."""

from __future__ import annotations

import json

import numpy as np
import pytest

from timescale import InfeasiblePathError, Limits, TimescaleError, load_path, load_robot, plan
from timescale.app.cli import main


@pytest.fixture(scope="module")
def lab2():
    # the paper's ellipse: f' != 0 at both ends, so the end speeds bind
    return load_robot("lab2"), load_path("paper-ellipse")


def _speed_at(p, which: int) -> float:
    prof = p.profile
    return float(prof.sdot(np.array([prof.s[0], prof.s[-1]]))[which])


def test_a_free_end_is_the_fastest_of_all_fixed_end_speeds(lab2):
    """The free end's time is at most that of every fixed end speed up to its arrival
    speed v, equal (1e-9) to the plan fixed at v itself, and a fixed end 1 % above v is
    no plan: v is the most any end speed can be."""
    robot, path = lab2
    free = plan(robot, path, Limits(end_speed="max"))
    v = _speed_at(free, 1)
    assert v > 1.0                                    # it arrives moving (rest: 3.05 s)
    for f in (0.0, 0.25, 0.5, 0.9, 0.99):
        fixed = plan(robot, path, Limits(end_speed=f * v))
        assert free.traversal_time <= fixed.traversal_time * (1 + 1e-12), f
    at_v = plan(robot, path, Limits(end_speed=v))
    assert at_v.traversal_time == pytest.approx(free.traversal_time, rel=1e-9)
    with pytest.raises(InfeasiblePathError, match="end speed"):
        plan(robot, path, Limits(end_speed=1.01 * v))


def test_a_free_start_is_the_fastest_start_from_which_the_end_is_reached(lab2):
    """A free start leaves at the largest speed from which the end (at rest) can still be
    reached: fixing the start there gives the same plan (1e-9), 1 % above it none."""
    robot, path = lab2
    free = plan(robot, path, Limits(start_speed="max"))
    v0 = _speed_at(free, 0)
    rest = plan(robot, path)
    assert v0 > 0 and free.traversal_time < rest.traversal_time
    fixed = plan(robot, path, Limits(start_speed=v0))
    assert fixed.traversal_time == pytest.approx(free.traversal_time, rel=1e-9)
    with pytest.raises(InfeasiblePathError, match="start speed"):
        plan(robot, path, Limits(start_speed=1.01 * v0))


def test_free_ends_agree_with_collocation_and_hold_the_limits_on_the_exported_motion(lab2):
    """Collocation with both ends free (an NLP, another method and discretisation)
    approaches the phase-plane time from above, within 0.2 % at 400 cells; the exported
    motion of the phase-plane plan holds the torque limits to 1e-6 by Pinocchio."""
    robot, path = lab2
    limits = Limits(start_speed="max", end_speed="max")
    pp = plan(robot, path, limits, check="pinocchio")
    col = plan(robot, path, limits, method="collocation", grid=400)
    assert pp.traversal_time <= col.traversal_time * (1 + 1e-6)
    assert col.traversal_time == pytest.approx(pp.traversal_time, rel=2e-3)
    assert pp.check.max_torque_ratio <= 1 + 1e-6
    assert not pp.warnings


@pytest.mark.parametrize("value", ["fast", "-1", "nan", "inf", True, "1e155"])
def test_a_speed_is_a_number_or_max(value):
    """1e155 made s'^2 overflow (an internal error at the second audit)."""
    with pytest.raises(TimescaleError, match=r"expected a finite path speed from 0 to "
                                             r"1e\+06 .* or 'max'"):
        Limits(end_speed={"-1": -1.0, "nan": float("nan"), "inf": float("inf"),
                          "1e155": 1e155}.get(value, value))


@pytest.mark.parametrize("args,status,words", [
    (["--start-speed=--"], 2, "--start-speed '--': expected a value"),   # an AttributeError
    (["--end-speed", "1e155"], 2, "end_speed 1e+155: expected a finite path speed"),
    # f' = 0 at a spline's end: the end speed used to be ignored there, unchecked
    (["--end-speed", "1000"], 3, "end speed 1000 1/s lies above the maximum velocity curve"),
    (["--start-speed", "1000"], 3, "start speed 1000 1/s lies above the maximum velocity"),
])
def test_speeds_the_limits_cannot_hold_are_refused_at_either_end(args, status, words, capsys):
    assert main(["plan", "--robot", "ur5", "--path", "ur5-demo", *args]) == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_the_command_line_takes_max_and_saves_it(tmp_path, capsys):
    out = tmp_path / "plan.npz"
    assert main(["plan", "--robot", "lab2", "--path", "paper-ellipse", "--end-speed", "max",
                 "--out", str(out), "--json", "-"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["limits"]["end_speed"] == "max"
    assert report["traversal_time"] < 2.9                      # at rest: 3.05 s
    # the saved plan exports (its limits are read back, "max" included)
    assert main(["export-c", str(out), "--out", str(tmp_path / "c"), "--kp", "81",
                 "--kv", "18", "--algorithm", "alg3"]) == 0
    capsys.readouterr()
    for bad in ("fast", "-1"):
        assert main(["plan", "--robot", "lab2", "--path", "paper-ellipse",
                     f"--start-speed={bad}"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: --start-speed {bad!r}: expected")


def test_executing_a_plan_that_arrives_moving_says_so(lab2):
    """execute() runs a plan to rest at the path's end: a free end arrives at speed, and
    the robot's braking after it is not part of the plan; one warning says so (and none
    for a plan that arrives at rest)."""
    from timescale import execute

    robot, path = lab2
    free = plan(robot, path, Limits(end_speed="max"))
    with pytest.warns(RuntimeWarning, match="arrives with the joints moving"):
        execute(free, robot, algorithm="nominal", kp=81, kv=18)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        execute(plan(robot, path), robot, algorithm="nominal", kp=81, kv=18)
