"""On-line model estimation (issue 13, item 1): the regressor against Pinocchio, the
estimator against the true plant."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from timescale import load_robot
from timescale.robot.regressor import dynamic_parameters, regressor


@pytest.mark.parametrize("name", ["lab2", "planar2", "ur5", "panda"])
def test_regressor_equals_pinocchio(name):
    """Y from our symbolic RNEA equals pinocchio.computeJointTorqueRegressor, and
    Y pi + tau_a equals pinocchio.rnea, for a plant whose inertias differ from the model
    the regressor was built from (a payload, scaled links): Y does not depend on them."""
    robot = load_robot(name)
    plant = robot.with_scaled_inertia(np.linspace(0.7, 1.6, robot.n))
    plant = plant.with_payload(0.8, com=[0.02, -0.03, 0.05])
    model, data = plant.pinocchio_model, plant.pinocchio_model.createData()
    rng = np.random.default_rng(4)
    fn = regressor(robot.tree)
    pi = dynamic_parameters(plant.tree)
    expected_pi = np.concatenate([model.inertias[i].toDynamicParameters()
                                  for i in range(1, model.njoints)])
    assert np.abs(pi - expected_pi).max() <= 1e-12 * max(1.0, np.abs(pi).max())
    for _ in range(5):
        q, v, a = (rng.uniform(-1.5, 1.5, robot.n) for _ in range(3))
        y, tau_a = fn(q, v, a)
        qp = plant.to_pinocchio_configuration(q)
        y_pin = pin.computeJointTorqueRegressor(model, data, qp, v, a)
        scale = np.abs(y_pin).max()
        assert np.abs(y - y_pin).max() <= 1e-10 * scale
        tau = pin.rnea(model, data, qp, v, a)
        assert np.abs(y @ pi + tau_a - tau).max() <= 1e-10 * max(1.0, np.abs(tau).max())


def _applied_acceleration(plant, rec):
    """q'' the plant had at each recorded state under the applied torque (Pinocchio's
    ABA: independent of the estimator's differencing)."""
    model, data = plant.pinocchio_model, plant.pinocchio_model.createData()
    return np.array([pin.aba(model, data, plant.to_pinocchio_configuration(q), v,
                             tau - plant.damping * v)
                     for q, v, tau in zip(rec.q[:-1], rec.qd[:-1], rec.tau)])


def test_lab2_mass_error_estimated():
    """The paper's robot 28 % heavier than its model, Algorithm 2: both link scales to
    2e-3 of the truth (measured 1e-5) from q, q' and the applied torque alone."""
    from timescale import execute, load_path, plan
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator

    robot = load_robot("lab2")
    plant = robot.with_scaled_inertia(1.28)
    run = execute(plan(robot, load_path("paper-ellipse")), plant, kp=81.0, kv=18.0)
    rec = run.record
    est = RecursiveEstimator(ParameterMap.of(robot), dt=run.config.dt, noise_std=1e-3)
    out = est.run(rec.q[:-1], rec.qd[:-1], rec.tau)
    assert np.abs(out[-1] - 0.28).max() <= 2e-3, out[-1]
    assert np.abs(out[len(out) // 4:] - 0.28).max() <= 5e-3  # and held from a quarter on


def test_ur5_payload_estimated_and_torque_predicted():
    """ur5 with an unmodelled 3 kg payload 5 cm out (README gains, Algorithm 2): its mass
    to 2 % (measured 0.25 %), its first moment m c_y to 5 % (measured 0.1 %), and the
    estimated model predicts the applied torque on the run, with q'' from Pinocchio's
    ABA of the true plant, 100x better than the nominal model (measured 1000x)."""
    from timescale import execute, load_path, plan
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator
    from timescale.robot.regressor import regressor

    robot = load_robot("ur5", damping=0.5)
    plant = robot.with_payload(3.0, com=[0, 0.05, 0])
    run = execute(plan(robot, load_path("ur5-demo")), plant, kp=2500.0, kv=100.0)
    rec = run.record
    params = ParameterMap.of(robot, payload_max=10.0)
    est = RecursiveEstimator(params, dt=run.config.dt)
    phi = est.run(rec.q[:-1], rec.qd[:-1], rec.tau)[-1]
    got = dict(zip(params.names, phi))
    assert got["payload_m"] == pytest.approx(3.0, rel=0.02)
    assert got["payload_mcy"] == pytest.approx(0.15, rel=0.05)
    a = _applied_acceleration(plant, rec)
    y, tau_a = regressor(robot.tree)(rec.q[:-1], rec.qd[:-1], a)
    v = rec.qd[:-1]

    def rms(pi, damping):
        return np.sqrt(np.mean((y @ pi + tau_a + damping * v - rec.tau) ** 2))
    nominal = rms(params.pi(np.zeros_like(phi)), robot.damping)
    estimated = rms(params.pi(phi), params.damping(phi))
    assert estimated * 100 <= nominal, (estimated, nominal)


def test_payload_picked_up_mid_path_is_followed():
    """A 2 kg payload picked up at s = 0.5 (plant_switch): the estimate stays near 0
    before (measured <= 0.012 kg) and is within 0.15 kg of 2 kg from 0.25 s after on
    (measured 0.115: the noise level read from the innovations slows a sudden change)."""
    from timescale import load_path, plan
    from timescale.online.controllers import Gains
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator
    from timescale.online.scaling import SecondaryLoop
    from timescale.simulation.loop_config import LoopConfig
    from timescale.simulation.run import run_config

    robot = load_robot("ur5", damping=0.5)
    after = robot.with_payload(2.0, com=[0, 0.05, 0])
    cfg = LoopConfig.from_plan(plan(robot, load_path("ur5-demo")), robot, "computed-torque",
                               Gains.of(2500.0, 100.0, 6), SecondaryLoop(),
                               plant_switch=(0.5, after), name="estimate_switch")
    rec, _ = run_config(cfg, 3.0)
    est = RecursiveEstimator(ParameterMap.of(robot, payload_max=10.0), dt=cfg.dt)
    mass = est.run(rec.q[:-1], rec.qd[:-1], rec.tau)[:, est.params.names.index("payload_m")]
    t = rec.t[:-1]
    t_switch = t[np.argmax(rec.s[:-1] >= 0.5)]
    assert np.abs(mass[t < t_switch]).max() <= 0.05
    assert np.abs(mass[t > t_switch + 0.25] - 2.0).max() <= 0.15


def test_no_excitation_no_change_and_bounded():
    """Bounded and safe where the data say nothing: a robot at rest without gravity
    (every regressor row zero) for 10 s leaves the estimate at its prior and the
    covariance under the prior's; absurd torques keep the estimate in its box."""
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator

    robot = load_robot("ur5", damping=0.5).with_gravity([0, 0, 0])
    params = ParameterMap.of(robot, payload_max=5.0, friction=True)
    est = RecursiveEstimator(params, dt=1e-3)
    n, steps = robot.n, 10_000
    q = np.tile(np.linspace(-1, 1, n), (steps, 1))
    out = est.run(q, np.zeros((steps, n)), np.zeros((steps, n)))
    assert np.abs(out).max() == 0.0 and est.updates == 0
    w = params.prior_std
    assert np.linalg.eigvalsh(est.P / np.outer(w, w)).max() <= 1 + 1e-9
    rng = np.random.default_rng(1)
    wild = RecursiveEstimator(params, dt=1e-3)
    qs = rng.uniform(-2, 2, (2000, n))
    out = wild.run(qs, rng.uniform(-3, 3, (2000, n)), 1e3 * rng.normal(size=(2000, n)))
    assert (out >= params.lower - 1e-12).all() and (out <= params.upper + 1e-12).all()


@pytest.mark.parametrize("noise_q,noise_qd,tol", [(0.0, 1e-3, 0.02), (1e-3, 1e-2, 0.05)])
def test_payload_estimated_through_measurement_noise(noise_q, noise_qd, tol):
    """Frozen from an outside audit: 1e-3 rad/s of noise on q' took the 3 kg payload
    estimate to 1.1 kg while the estimator trusted its fixed noise_std; the noise level
    from the innovations keeps it within 2 % (measured 0.23 %), and within 5 % with
    1e-3 rad + 1e-2 rad/s (measured 1.9 %), for three noise seeds."""
    from timescale import execute, load_path, plan
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator

    robot = load_robot("ur5", damping=0.5)
    plant = robot.with_payload(3.0, com=[0, 0.05, 0])
    rec = execute(plan(robot, load_path("ur5-demo")), plant, kp=2500.0, kv=100.0).record
    params = ParameterMap.of(robot, payload_max=10.0)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        q = rec.q[:-1] + rng.normal(0, noise_q, rec.q[:-1].shape)
        v = rec.qd[:-1] + rng.normal(0, noise_qd, rec.qd[:-1].shape)
        phi = RecursiveEstimator(params, dt=1e-3).run(q, v, rec.tau)[-1]
        assert phi[params.names.index("payload_m")] == pytest.approx(3.0, rel=tol), seed


def test_physical_makes_the_payload_a_rigid_body_within_its_radius():
    """``ParameterMap.physical``: a rigid payload within the radius is left as it is; an
    estimate with the centre of mass too far out or a negative inertia becomes one
    (checked by rebuilding the body: Pinocchio's Inertia of the result has a centre of mass
    within the radius and a positive semi-definite rotational inertia)."""
    import pinocchio as pin

    from timescale.online.error_model import ParameterMap

    robot = load_robot("ur5")
    pm = ParameterMap.of(robot, scales=False, payload_max=10.0, payload_radius=0.2)
    k = pm.names.index("payload_m")

    def body(phi):
        return pin.Inertia.FromDynamicParameters(np.asarray(phi[k:k + 10], float))

    good = np.zeros(pm.size)
    good[k:k + 10] = pin.Inertia(3.0, np.array([0.0, 0.05, 0.0]),
                                 np.diag([0.01, 0.02, 0.03])).toDynamicParameters()
    assert np.allclose(pm.physical(good.copy()), good, atol=1e-14)
    rng = np.random.default_rng(0)
    for _ in range(200):
        phi = rng.uniform(pm.lower, pm.upper)
        out = pm.physical(phi.copy())
        b = body(out)
        assert np.linalg.norm(b.lever) <= 0.2 * (1 + 1e-9)
        assert np.linalg.eigvalsh(b.inertia).min() >= -1e-12
        assert np.all(out >= pm.lower - 1e-12) and np.all(out <= pm.upper + 1e-12)


def test_held_torque_pairs_the_difference_with_the_zero_order_hold():
    """The paper's sampled experiment (h = 17 ms, torque held over each sample, masses
    +10 % / +5 %, friction 1.5x): pairing the central difference of q' with the mean of the
    two held torques estimates the first link's scale within 5e-3 of +0.10 (measured
    4.3e-3); pairing it with the sample's own torque, as a continuous record would be,
    misses by 1.1e-2."""
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator
    from timescale.simulation.run import run_config
    from timescale.simulation.scenario import build, load_scenario

    cfg, _ = build(load_scenario("paper-experiment"))
    rec, _ = run_config(cfg, 4.0)
    pm = ParameterMap.of(cfg.model, friction=True)
    errors = {}
    for held in (False, True):
        est = RecursiveEstimator(pm, cfg.dt, filter_hz=0.2 / cfg.dt, torque_jump=0.1,
                                 held_torque=held)
        est.feed(rec.q[:-1], rec.qd[:-1], rec.tau)
        errors[held] = abs(est.phi[0] - 0.10)
    assert errors[True] <= 5e-3 and errors[True] < 0.5 * errors[False], errors


def test_at_bounds_names_what_the_box_holds():
    """``ParameterMap.at_bounds``: a payload mass at payload_max and a centre of mass on the
    radius are named; a payload inside both, or of no mass, is not."""
    from timescale.online.error_model import ParameterMap

    pm = ParameterMap.of(load_robot("ur5"), scales=False, payload_max=10.0, payload_radius=0.2)
    k = pm.names.index("payload_m")
    phi = np.zeros(pm.size)
    assert pm.at_bounds(phi) == []
    phi[k], phi[k + 2] = 5.0, 5.0 * 0.05
    assert pm.at_bounds(phi) == []
    phi[k], phi[k + 2] = 10.0, 10.0 * 0.2
    assert pm.at_bounds(phi) == ["payload_m", "payload_radius"]
    lab = ParameterMap.of(load_robot("lab2"))
    assert lab.at_bounds(lab.upper.copy()) == list(lab.names)


@pytest.mark.parametrize("case", ["ur5 payload + friction, in pieces", "lab2 scales, held"])
def test_c_estimator_equals_its_numpy_twin(case):
    """The estimator's per-sample loop in C (rls_kernel.c) and in numpy give the same
    estimates to 1e-10 (relative to the box) at every sample, with the hold-offs after
    torque steps, the covariance clipping and the bounds all exercised; fed in pieces of
    any length, and after as many samples the same state (filters, covariance, counts)."""
    from timescale import execute, load_path, plan
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator, _kernel

    assert _kernel() is not None
    if case.startswith("ur5"):
        robot = load_robot("ur5", damping=0.5)
        run = execute(plan(robot, load_path("ur5-demo")), robot.with_payload(3.0, [0, .05, 0]),
                      kp=2500.0, kv=100.0)
        params, held = ParameterMap.of(robot, payload_max=10.0, friction=True), False
    else:
        robot = load_robot("lab2")
        run = execute(plan(robot, load_path("paper-ellipse")),
                      robot.with_scaled_inertia([1.3, 0.8]), kp=81.0, kv=18.0)
        params, held = ParameterMap.of(robot, friction=True), True
    rec = run.record
    q, v, tau = rec.q[:-1], rec.qd[:-1], rec.tau
    fast, slow = (RecursiveEstimator(params, dt=run.config.dt, held_torque=held, native=nat)
                  for nat in (True, False))
    cuts = [0, 1, 7, 400, 401, q.shape[0] // 2, q.shape[0]]
    a = np.vstack([fast.feed(q[i:j], v[i:j], tau[i:j]) for i, j in zip(cuts[:-1], cuts[1:])])
    b = np.vstack([slow.feed(q[i:j], v[i:j], tau[i:j]) for i, j in zip(cuts[:-1], cuts[1:])])
    width = params.upper - params.lower
    assert a.shape == b.shape and np.abs((a - b) / width).max() <= 1e-10
    assert fast.updates == slow.updates > q.shape[0] // 2
    np.testing.assert_allclose(fast.P, slow.P, rtol=1e-9, atol=1e-12 * np.abs(slow.P).max())
    np.testing.assert_allclose(fast.noise_var, slow.noise_var, rtol=1e-9)
    assert np.abs(a[-1] - a[len(a) // 2]).max() > 0  # (the estimate moved: not a constant)
