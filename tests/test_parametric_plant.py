"""One compiled closed loop for every plant of a robot: the plant's inertial parameters,
friction and torque limits as data of the generated step (issue 12, item 1)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from timescale import load_path, load_robot, plan
from timescale.codegen.compile import stats
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.simulation.closed_loop import rollout
from timescale.simulation.loop_config import LoopConfig
from timescale.simulation.run import run_config
from timescale.simulation.twin import reference_run


def _variation(robot, rng):
    """A random plant: per-link inertia scale, payload (mass, com), friction, torque limits."""
    plant = robot.with_scaled_inertia(rng.uniform(0.8, 1.5, robot.n))
    if rng.uniform() < 0.7:
        plant = plant.with_payload(rng.uniform(0.05, 1.0), com=rng.uniform(-0.05, 0.05, 3))
    plant = plant.with_friction(robot.damping * rng.uniform(0.5, 2.0, robot.n) + 1e-4)
    return plant.with_torque_limits(robot.torque_limits * rng.uniform(0.8, 1.2, robot.n))


@pytest.fixture(scope="module")
def lab2():
    robot = load_robot("lab2")
    return robot, plan(robot, load_path("paper-ellipse"))


def test_twenty_plants_one_compile(lab2):
    """20 random plants through one parametric library give the metrics of the loops
    compiled per plant (to 1e-10), and the parametric one compiles once."""
    robot, p = lab2
    rng = np.random.default_rng(11)
    base = LoopConfig.from_plan(p, robot, "computed-torque", Gains.of(81.0, 18.0, 2),
                                SecondaryLoop("alg2"), name="param")
    plants = [_variation(robot, rng) for _ in range(20)]
    parametric_compiles = []
    for i, plant in enumerate(plants):
        cfg = dataclasses.replace(base, plant=plant, parametric_plant=True)
        before = stats["compiled"] + stats["loaded_from_cache"]
        rec_p, m_p = run_config(cfg, 6.0)
        parametric_compiles.append(stats["compiled"] + stats["loaded_from_cache"] - before)
        per_plant = dataclasses.replace(base, plant=plant, name=f"param_ref_{i}")
        rec_c, m_c = run_config(per_plant, 6.0)
        assert rec_p.z.shape == rec_c.z.shape
        assert np.abs(rec_p.z - rec_c.z).max() <= 1e-10
        for key in ("max_path_error", "rms_path_error", "max_tracking_error", "min_gamma",
                    "end_error"):
            assert m_p[key] == pytest.approx(m_c[key], abs=1e-10), key
        assert m_p["end_reason"] == m_c["end_reason"]
    # the first parametric run built (or loaded) its library; the other 19 reused it
    assert parametric_compiles[0] <= 1 and sum(parametric_compiles[1:]) == 0


def test_parametric_ur5_equals_python_twin():
    """The parametric step against the plain-Python loop with the plant's own
    (non-parametric) dynamics: a payload ur5, step by step to 1e-10."""
    robot = load_robot("ur5", damping=0.5)
    p = plan(robot, load_path("ur5-demo"))
    plant = robot.with_payload(3.0, com=[0, 0.05, 0]).with_friction(0.8)
    cfg = LoopConfig.from_plan(p, plant, "computed-torque", Gains.of(2500.0, 100.0, 6),
                               SecondaryLoop("alg2"), parametric_plant=True, name="param_ur5")
    c, r = rollout(cfg, 200), reference_run(cfg, 200)
    assert np.abs(c.z - r.z).max() <= 1e-10


def test_parametric_projection_plans_a_variant_exactly_and_compiles_nothing(lab2):
    """The true plant's own minimum time through the tree's parametric projection equals
    the per-robot projection's (the same profile to round-off), and a second variant
    compiles nothing."""
    robot, _ = lab2
    path = load_path("paper-ellipse")
    rng = np.random.default_rng(5)
    first, second = _variation(robot, rng), _variation(robot, rng)
    a = plan(first, path, parametric=True)
    b = plan(first, path)
    assert a.traversal_time == pytest.approx(b.traversal_time, rel=1e-12)
    assert np.abs(a.profile.s - b.profile.s).max() <= 1e-12
    assert np.abs(a.profile.xa - b.profile.xa).max() <= 1e-9 * b.profile.xa.max()
    before = stats["compiled"]
    c = plan(second, path, parametric=True)
    assert stats["compiled"] == before
    assert c.traversal_time == pytest.approx(plan(second, path).traversal_time, rel=1e-12)


def test_loop_constants_and_gains_are_data(lab2):
    """Other ``alpha, beta, k, a`` and gains reuse the compiled step (a sweep over them
    compiles nothing), and the step still equals the plain-Python loop with those
    numbers, step by step to 1e-10."""
    robot, p = lab2
    plant = robot.with_scaled_inertia(1.2)
    base = LoopConfig.from_plan(p, plant, "computed-torque", Gains.of(81.0, 18.0, 2),
                                SecondaryLoop("alg2"), parametric_plant=True, name="consts")
    rollout(base, 10)
    before = stats["compiled"] + stats["loaded_from_cache"]
    runs = []
    for alpha, beta, k, a, kp in ((5.0, 0.5, 1.5, 0.1, 49.0), (40.0, 1.0, 8.0, 0.01, 144.0)):
        cfg = dataclasses.replace(base, loop=SecondaryLoop("alg2", alpha, beta, k, a),
                                  gains=Gains.of(kp, 2 * np.sqrt(kp), 2))
        c, r = rollout(cfg, 1500), reference_run(cfg, 1500)
        assert np.abs(c.z - r.z).max() <= 1e-10
        runs.append(c)
    assert stats["compiled"] + stats["loaded_from_cache"] == before
    assert np.abs(runs[0].z - runs[1].z).max() > 1e-3  # the numbers did change the run


def test_execute_with_a_parametric_plant(lab2):
    """execute(..., parametric_plant=True): the metrics of the per-plant compiled loop
    (1e-10), and a second plant compiles nothing."""
    from timescale import execute

    robot, p = lab2
    rng = np.random.default_rng(21)
    plants = [_variation(robot, rng) for _ in range(2)]
    execute(p, plants[0], kp=81.0, kv=18.0, parametric_plant=True)
    before = stats["compiled"] + stats["loaded_from_cache"]
    for plant in plants:
        a = execute(p, plant, kp=81.0, kv=18.0, parametric_plant=True).metrics
        assert stats["compiled"] + stats["loaded_from_cache"] == before
        b = execute(p, plant, kp=81.0, kv=18.0).metrics
        for key in ("max_path_error", "end_error", "min_gamma"):
            assert a[key] == pytest.approx(b[key], abs=1e-10), key
        before = stats["compiled"] + stats["loaded_from_cache"]
