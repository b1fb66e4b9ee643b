"""On-line model estimation (issue 13, item 1): the regressor against Pinocchio, the
estimator against the true plant."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from timescale import load_robot
from timescale.regressor import dynamic_parameters, regressor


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
