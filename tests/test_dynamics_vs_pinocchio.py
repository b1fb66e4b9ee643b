"""Our symbolic RNEA / CRBA / ABA against Pinocchio's numeric ones, at random states.

Tolerance: max abs error <= 1e-9 in N m (torques), kg m^2 (mass matrix) and
rad/s^2 (accelerations), with the states scaled as in ``conftest.random_states``
(torques up to a few hundred N m, so 1e-9 is ~1e-11 relative: round-off only).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states

from timescale import RobotModelError, load_robot

ARMS = ["ur5", "panda", "kinova", "talos_arm", "xarm7"]
N_STATES = 50
TOL = 1e-9


@pytest.fixture(scope="module", params=ARMS)
def arm(request):
    return load_robot(request.param)


def _pinocchio(robot, q, v, a, tau):
    model = robot.pinocchio_model
    data = model.createData()
    qp = robot.to_pinocchio_configuration(q)
    D = robot.damping
    rnea, crba, aba, nle, grav = [], [], [], [], []
    for k in range(q.shape[0]):
        rnea.append(pin.rnea(model, data, qp[k], v[k], a[k]).copy())
        M = pin.crba(model, data, qp[k])
        crba.append(np.triu(M) + np.triu(M, 1).T)
        # Pinocchio's aba has no viscous friction: subtract it from the torque.
        aba.append(pin.aba(model, data, qp[k], v[k], tau[k] - D * v[k]).copy())
        nle.append(pin.nonLinearEffects(model, data, qp[k], v[k]).copy())
        grav.append(pin.computeGeneralizedGravity(model, data, qp[k]).copy())
    return [np.array(x) for x in (rnea, crba, aba, nle, grav)]


def test_continuous_joints_are_angles():
    kinova = load_robot("kinova")
    model = kinova.pinocchio_model
    assert model.nq == 9 and model.nv == 6 and kinova.n == 6


def test_locked_fingers():
    panda = load_robot("panda")
    assert panda.n == 7 and not any("finger" in j for j in panda.joint_names)
    # finger 2 mimics finger 1 in the URDF: kept moving, it is refused (timescale's joints
    # are independent); locked, finger 1 moves alone
    with pytest.raises(RobotModelError, match="'panda_finger_joint2' mimics joint "
                                              "'panda_finger_joint1'"):
        load_robot("panda", locked={})
    assert load_robot("panda", locked={"panda_finger_joint2": 0.0}).n == 8


@pytest.mark.parametrize("path_kind", ["compiled batch", "symbolic function"])
def test_against_pinocchio(arm, rng, path_kind):
    q, v, a, tau = random_states(arm, rng, N_STATES)
    rnea, crba, aba, nle, grav = _pinocchio(arm, q, v, a, tau)
    if path_kind == "compiled batch":
        ours = (arm.inverse_dynamics(q, v, a), arm.mass_matrix(q),
                arm.forward_dynamics(q, v, tau), arm.bias(q, v), arm.gravity(q))
    else:  # the SX functions, one point at a time through CasADi's VM
        f = arm.functions
        ours = tuple(np.array([np.array(fn(*args)).squeeze() for args in zip(*ins)])
                     for fn, ins in [(f["inverse_dynamics"], (q, v, a)), (f["mass_matrix"], (q,)),
                                     (f["forward_dynamics"], (q, v, tau)), (f["bias"], (q, v)),
                                     (f["gravity"], (q,))])
    for name, mine, ref in zip(["rnea", "crba", "aba", "bias", "gravity"], ours,
                               (rnea, crba, aba, nle, grav)):
        err = np.abs(mine - ref).max()
        assert err <= TOL, f"{arm.name} {name}: max abs error {err:.3g}"


def test_friction_is_viscous_and_separate(rng):
    """Viscous friction is the coefficients the user gives (a per-joint mapping), times
    q': in friction(), and in forward dynamics as Pinocchio's aba of tau - D q'; the
    inverse dynamics and the bias leave it out (pinocchio.rnea, nonLinearEffects)."""
    base = load_robot("ur5")
    given = {name: 0.5 + 0.25 * i for i, name in enumerate(base.joint_names)}
    arm = base.with_friction(given)
    D = np.array([given[name] for name in base.joint_names])
    q, v, a, tau = random_states(arm, rng, 8)
    np.testing.assert_allclose(arm.friction(q, v), D * v, rtol=1e-15, atol=0)
    model, data = arm.pinocchio_model, arm.pinocchio_model.createData()
    qp = arm.to_pinocchio_configuration(q)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(arm.forward_dynamics(q[k], v[k], tau[k]),
                                   pin.aba(model, data, qp[k], v[k], tau[k] - D * v[k]),
                                   rtol=0, atol=TOL)
        np.testing.assert_allclose(arm.inverse_dynamics(q[k], v[k], a[k]),
                                   pin.rnea(model, data, qp[k], v[k], a[k]), rtol=0, atol=TOL)
        np.testing.assert_allclose(arm.bias(q[k], v[k]),
                                   pin.nonLinearEffects(model, data, qp[k], v[k]), rtol=0,
                                   atol=TOL)


def test_forward_inverts_inverse(arm, rng):
    """forward_dynamics(q, v, ID(q, v, a) + D v) == a: a closed loop of our own two algorithms."""
    q, v, a, _ = random_states(arm, rng, 20)
    tau = arm.inverse_dynamics(q, v, a) + arm.friction(q, v)
    np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), a, rtol=0, atol=1e-8)


UNALIGNED = """<?xml version="1.0"?>
<robot name="skew">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/><mass value="2"/>
    <inertia ixx="0.03" iyy="0.02" izz="0.01" ixy="0.001" ixz="0" iyz="0.002"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.3 0 0.1"/><mass value="1.5"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0.1 0"/><mass value="0.5"/>
    <inertia ixx="0.005" iyy="0.005" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="r" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0.6 0.8"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="p" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0.2" rpy="0.3 -0.2 0.1"/><axis xyz="0.48 0.6 0.64"/>
    <limit lower="-0.5" upper="0.5" effort="100" velocity="1"/></joint>
  <joint name="c" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0.1 0"/><axis xyz="1 1 0"/><limit effort="10" velocity="3"/></joint>
</robot>
"""


def test_unaligned_axes_against_pinocchio(tmp_path, rng):
    """Revolute, prismatic and continuous joints about unaligned axes (one of each)."""
    file = tmp_path / "skew.urdf"
    file.write_text(UNALIGNED)
    robot = load_robot(str(file))
    kinds = [j.shortname() for j in robot.pinocchio_model.joints[1:]]
    assert kinds == ["JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned",
                     "JointModelRevoluteUnboundedUnaligned"]
    q, v, a, tau = random_states(robot, rng, N_STATES)
    rnea, crba, aba, nle, grav = _pinocchio(robot, q, v, a, tau)
    assert np.abs(robot.inverse_dynamics(q, v, a) - rnea).max() <= TOL
    assert np.abs(robot.mass_matrix(q) - crba).max() <= TOL
    assert np.abs(robot.forward_dynamics(q, v, tau) - aba).max() <= TOL
    assert np.abs(robot.gravity(q) - grav).max() <= TOL


def test_panda_with_fingers_unaligned_prismatic(rng):
    panda = load_robot("panda", locked={"panda_finger_joint2": 0.0},
                       velocity_limits={"panda_finger_joint1": 0.2})
    q, v, a, tau = random_states(panda, rng, N_STATES)
    rnea, crba, aba, _, _ = _pinocchio(panda, q, v, a, tau)
    assert np.abs(panda.inverse_dynamics(q, v, a) - rnea).max() <= TOL
    assert np.abs(panda.mass_matrix(q) - crba).max() <= TOL
    # the fingers weigh 15 g: their rows of M^-1 are large, so accelerations are
    # compared relative to their size
    ours = panda.forward_dynamics(q, v, tau)
    assert np.abs(ours - aba).max() <= 1e-9 * max(1.0, np.abs(aba).max())
