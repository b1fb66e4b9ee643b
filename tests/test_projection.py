"""Projection identity (paper eq. 2) against Pinocchio, evaluated independently.

For random (s, s', s''): a1 s'' + a2 s'^2 + a3 s' + a4 must equal
pinocchio.rnea(f, f' s', f' s'' + f'' s'^2) + D f' s'.  Path values come from
our path (checked separately against finite differences).  Tolerance 1e-9 N m.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from timescale import load_path, load_robot, project

CASES = [("lab2", "paper-ellipse"), ("planar2", "paper-ellipse"), ("ur5", "ur5-demo"),
         ("panda", "panda-demo")]


@pytest.mark.parametrize("robot_name,path_name", CASES)
def test_projection_identity(robot_name, path_name, rng):
    robot, path = load_robot(robot_name), load_path(path_name)
    proj = project(robot, path)
    s = rng.uniform(path.s0, path.sf, 60)
    sd = rng.uniform(0, 3, 60)
    sdd = rng.uniform(-5, 5, 60)
    sample = proj.sample(s)
    ours = sample.torque(sd, sdd)
    model = robot.pinocchio_model
    data = model.createData()
    q = robot.to_pinocchio_configuration(sample.q)
    for k in range(s.size):
        v = sample.dq[k] * sd[k]
        a = sample.dq[k] * sdd[k] + sample.ddq[k] * sd[k] ** 2
        ref = pin.rnea(model, data, q[k], v, a) + robot.damping * v
        err = np.abs(ours[k] - ref).max()
        assert err <= 1e-9, f"{robot_name}: s={s[k]}: error {err:.3g}"


def test_terms_are_separate():
    """a3 is the friction term alone and a4 gravity alone, each against a reference of
    its own: lab2's a3 is the paper's d_i f_i'(s) (eq. 25: d = 0.0048, f' = (0.4 sin s,
    0.8 cos s)) and its a4 zero; planar2's a4 is Pinocchio's generalized gravity at f(s)."""
    s = np.linspace(0, 6, 7)
    lab = project(load_robot("lab2"), load_path("paper-ellipse")).sample(s)
    fd = np.column_stack([0.4 * np.sin(s), 0.8 * np.cos(s)])
    np.testing.assert_allclose(lab.a3, 0.0048 * fd, rtol=1e-13, atol=1e-16)
    np.testing.assert_array_equal(lab.a4, 0.0)
    planar = load_robot("planar2")
    sample = project(planar, load_path("paper-ellipse")).sample(s)
    model = planar.pinocchio_model
    data = model.createData()
    gravity = np.array([pin.computeGeneralizedGravity(model, data, q) for q in sample.q])
    assert np.abs(gravity).max() > 1.0  # (gravity acts: the check is not of zeros)
    np.testing.assert_allclose(sample.a4, gravity, rtol=0, atol=1e-12)
    lab = project(load_robot("lab2"), load_path("paper-ellipse")).sample([1.0])
    np.testing.assert_allclose(lab.a1[0], 0.05 * np.array([0.4 * np.sin(1), 0.8 * np.cos(1)]))
    np.testing.assert_allclose(lab.a2[0], 0.05 * np.array([0.4 * np.cos(1), -0.8 * np.sin(1)]))


def test_compiled_equals_uncompiled():
    robot, path = load_robot("panda"), load_path("panda-demo")
    s = np.linspace(0, 1, 257)
    a = project(robot, path, compiled=True).sample(s)
    b = project(robot, path, compiled=False).sample(s)
    for name in ("q", "dq", "ddq", "a1", "a2", "a3", "a4"):
        assert np.abs(getattr(a, name) - getattr(b, name)).max() <= 1e-12, name


def test_sample_outside_interval_is_refused():
    from timescale import TimescaleError

    proj = project(load_robot("lab2"), load_path("paper-ellipse"))
    with pytest.raises(TimescaleError, match=r"s must lie in \[0, 6.28319\]"):
        proj.sample([7.0])
