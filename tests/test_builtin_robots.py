"""lab2 and planar2 against their closed forms (written here, independently of the tree code)."""

from __future__ import annotations

import numpy as np
from conftest import random_states

from timescale import load_robot

TOL = 1e-12


def test_lab2_is_eq25(rng):
    """m_i q_i'' + d_i q_i' = tau_i, m = 0.05, d = 0.0048, |tau_i| <= 0.2 (paper eq. 25)."""
    lab = load_robot("lab2")
    q, v, a, tau = random_states(lab, rng, 50)
    m, d = 0.050, 0.0048
    np.testing.assert_allclose(lab.inverse_dynamics(q, v, a), m * a, atol=TOL)
    np.testing.assert_allclose(lab.friction(q, v), d * v, atol=TOL)
    np.testing.assert_allclose(lab.gravity(q), 0 * q, atol=TOL)
    np.testing.assert_allclose(lab.mass_matrix(q), np.broadcast_to(m * np.eye(2), (50, 2, 2)),
                               atol=TOL)
    np.testing.assert_allclose(lab.forward_dynamics(q, v, tau), (tau - d * v) / m, atol=1e-10)
    np.testing.assert_array_equal(lab.torque_limits, [0.2, 0.2])


def _planar2_closed_form(q, v, a):
    """Spong, Hutchinson & Vidyasagar, eq. (7.85)-(7.87), gravity along -y."""
    m1, m2, l1, lc1, lc2, I1, I2, g = 1.0, 0.8, 1.0, 0.5, 0.4, 0.0833, 0.0427, 9.81
    q1, q2 = q[:, 0], q[:, 1]
    c2 = np.cos(q2)
    d11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2
    d12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
    d22 = m2 * lc2**2 + I2
    h = -m2 * l1 * lc2 * np.sin(q2)
    M = np.stack([np.stack([d11, d12], -1), np.stack([d12, d22 * np.ones_like(d11)], -1)], -2)
    cor = np.stack([h * v[:, 1] ** 2 + 2 * h * v[:, 0] * v[:, 1], -h * v[:, 0] ** 2], -1)
    grav = np.stack([(m1 * lc1 + m2 * l1) * g * np.cos(q1) + m2 * lc2 * g * np.cos(q1 + q2),
                     m2 * lc2 * g * np.cos(q1 + q2)], -1)
    tau = np.einsum("kij,kj->ki", M, a) + cor + grav
    return M, cor, grav, tau


def test_planar2_closed_form(rng):
    arm = load_robot("planar2")
    q, v, a, tau = random_states(arm, rng, 50)
    M, cor, grav, tau_ref = _planar2_closed_form(q, v, a)
    np.testing.assert_allclose(arm.mass_matrix(q), M, atol=TOL)
    np.testing.assert_allclose(arm.gravity(q), grav, atol=1e-11)
    np.testing.assert_allclose(arm.bias(q, v), cor + grav, atol=1e-11)
    np.testing.assert_allclose(arm.inverse_dynamics(q, v, a), tau_ref, atol=1e-11)
    qdd = np.linalg.solve(M, (tau - cor - grav - 0.1 * v)[..., None])[..., 0]
    np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), qdd, atol=1e-9)


def test_variations_leave_the_original(rng):
    lab = load_robot("lab2")
    heavy = lab.with_scaled_inertia(1.05)
    q, v, a, _ = random_states(lab, rng, 10)
    np.testing.assert_allclose(heavy.inverse_dynamics(q, v, a), 1.05 * 0.05 * a, atol=TOL)
    np.testing.assert_allclose(lab.inverse_dynamics(q, v, a), 0.05 * a, atol=TOL)
    per_joint = lab.with_scaled_inertia({"joint2": 2.0})
    np.testing.assert_allclose(per_joint.mass_matrix(q[0]), np.diag([0.05, 0.1]), atol=TOL)
    slick = lab.with_friction([0.0, 0.01])
    np.testing.assert_allclose(slick.friction(q, v), v * [0.0, 0.01], atol=TOL)
    np.testing.assert_allclose(lab.friction(q, v), v * 0.0048, atol=TOL)


def test_payload_adds_gravity_of_a_point_mass(rng):
    """A point payload m at the last joint's origin adds m g J^T to the gravity torque;
    checked against Pinocchio's own Jacobian of the last joint frame."""
    import pinocchio as pin

    ur5 = load_robot("ur5")
    loaded = ur5.with_payload(2.0)
    model = ur5.pinocchio_model
    data = model.createData()
    q = random_states(ur5, rng, 5)[0]
    extra = loaded.gravity(q) - ur5.gravity(q)
    for k in range(5):
        pin.computeJointJacobians(model, data, q[k])
        J = pin.getJointJacobian(model, data, model.njoints - 1, pin.LOCAL_WORLD_ALIGNED)
        J_lin_world = J[:3]
        expected = J_lin_world.T @ (2.0 * np.array([0, 0, 9.81]))
        np.testing.assert_allclose(extra[k], expected, atol=1e-9)
    assert loaded.name != ur5.name
    np.testing.assert_allclose(ur5.gravity(q), load_robot("ur5").gravity(q), atol=0)
