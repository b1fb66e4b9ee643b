"""Algorithm 3 (timescale.simulation.adaptive): its parts against independent computations, the
generated-C loop against its plain-Python twin, and the issue's targets read from the
executed motion itself (the robot's q(t), not the loop's own metrics)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from timescale import load_robot
from timescale.errors import TimescaleError

#: the paper's case: the true plant's own minimum time on the path (s), from the issue
PAPER_MIN_TIME = 3.130


def _brute_path_error(path, q: np.ndarray, points: int = 5001) -> np.ndarray:
    """Euclidean distance from each q to the path, by brute force: to every segment of
    the polyline through ``points`` samples of f (independent of timescale.simulation.metrics; the
    chord's sag, h^2 |f''| / 8 with h the sample spacing, bounds its error: < 1e-6 here)."""
    s = np.linspace(path.s0, path.sf, points)
    f = path(s)[0]
    a, d = f[:-1], np.diff(f, axis=0)
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    out = np.empty(len(q))
    for i in range(0, len(q), 64):
        block = q[i:i + 64][:, None, :]
        u = np.clip(((block - a) * d).sum(axis=2) / dd, 0.0, 1.0)
        gap = block - a - u[..., None] * d
        out[i:i + 64] = np.sqrt((gap * gap).sum(axis=2).min(axis=1))
    return out


def _arrival(path, rec, tol: float = 1e-3) -> float | None:
    """First time the reference is at sf and the robot within ``tol`` (inf-norm) of f(sf)."""
    gap = np.abs(rec.q - path(path.sf)[0]).max(axis=1)
    ok = (rec.s >= path.sf) & (gap <= tol)
    return float(rec.t[np.argmax(ok)]) if ok.any() else None


def _case(scenario: str, plant):
    from timescale.simulation.scenario import build, load_scenario

    cfg, plan = build(load_scenario(scenario), "alg2")
    return dataclasses.replace(cfg, plant=plant(cfg.model)), plan


def test_inertial_parameters_invert_dynamic_parameters():
    from timescale.robot.regressor import dynamic_parameters, inertial_parameters

    for name in ("lab2", "ur5", "panda"):
        tree = load_robot(name).with_payload(2.0, [0.01, 0.05, -0.02]).tree
        back = inertial_parameters(dynamic_parameters(tree))
        assert np.allclose(back, tree.inertial_parameters(), rtol=0, atol=1e-12)


def test_feed_in_pieces_equals_run_on_the_record():
    """The on-line estimator, fed a record in uneven pieces, gives exactly the off-line
    estimates (central differences, same filters and hold-offs) but for the last sample,
    which it has not processed yet."""
    from timescale.online.error_model import ParameterMap
    from timescale.online.estimation import RecursiveEstimator

    cfg, _ = _case("ur5-payload", lambda m: m.with_payload(3.0, [0, 0.05, 0]))
    from timescale.simulation.closed_loop import rollout

    rec = rollout(cfg, 600)
    n = cfg.n
    q, v, tau = rec.z[:-1, :n], rec.z[:-1, n:2 * n], rec.y[:, n:2 * n]
    pmap = ParameterMap.of(cfg.model, scales=False, payload_max=10.0)
    whole = RecursiveEstimator(pmap, cfg.dt).run(q, v, tau)
    online = RecursiveEstimator(pmap, cfg.dt)
    cuts = [0, 1, 7, 150, 151, 420, 600]
    pieces = [online.feed(q[a:b], v[a:b], tau[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    fed = np.vstack(pieces)
    assert fed.shape == (599, pmap.size)
    assert np.abs(fed - whole[:-1]).max() <= 1e-12 * max(1.0, np.abs(whole).max())
    assert abs(whole[-1, 0] - 3.0) < 0.05  # and the estimate is the payload's


def test_model_as_data_equals_the_compiled_in_model():
    """The step reading its controller model as data, at the model's own values, runs the
    same loop as the step with the model compiled in (1e-10)."""
    from timescale.simulation.closed_loop import rollout
    from timescale.simulation.loop_config import model_parameters

    cfg, _ = _case("paper-fig5", lambda m: m.with_scaled_inertia(1.05))
    data = dataclasses.replace(cfg, model_parameters=model_parameters(cfg.model))
    a, b = rollout(cfg, 1500), rollout(data, 1500)
    assert np.abs(a.z - b.z).max() <= 1e-10
    assert np.abs(a.y - b.y).max() <= 1e-10 * max(1.0, np.abs(a.y).max())


def test_replan_from_a_state_on_the_plan_keeps_its_remaining_time():
    """Re-planned from (s, s'_n(s)) with the model's own parameters and no headroom, the
    rest of the path takes what the plan's profile takes from s (within 2e-4 relative:
    the sweeps on the plan's grid, without its certification between the nodes)."""
    from timescale import replan

    _, plan = _case("paper-fig5", lambda m: m)
    prof = plan.profile
    for s in (0.3, 1.1, 2.5):
        sd = float(np.sqrt(prof.x(np.array([s]))[0][0]))
        new = replan(plan.constraints, s, sd, grid=plan.grid)
        t_plan = prof.traversal_time - float(prof.time_at(np.array([s]))[0])
        assert new.s0 == pytest.approx(s)
        assert abs(new.traversal_time / t_plan - 1) <= 2e-4, (s, new.traversal_time, t_plan)


def test_alg3_generated_c_equals_its_python_twin():
    """The same Algorithm 3 run (estimates, re-plans and all) with the generated-C step and
    with the plain-Python step: equal to 1e-10 over 0.6 s (six re-plans)."""
    from timescale.simulation.adaptive import Adaptation, run_adaptive

    cfg, plan = _case("paper-fig5", lambda m: m.with_scaled_inertia(1.2))
    ad = Adaptation(period=0.1)
    c_rec, _, c_log = run_adaptive(cfg, plan.constraints, plan.grid, ad, 0.6)
    p_rec, _, p_log = run_adaptive(cfg, plan.constraints, plan.grid, ad, 0.6, twin=True)
    assert len(c_log.replans) == len(p_log.replans) >= 4
    assert c_rec.z.shape == p_rec.z.shape
    assert np.abs(c_rec.z - p_rec.z).max() <= 1e-10
    assert np.abs(c_log.estimate - p_log.estimate).max() <= 1e-10


def _alg2_and_alg3(scenario, plant, adaptation, duration):
    from timescale.simulation.adaptive import run_adaptive
    from timescale.simulation.run import run_config

    cfg, plan = _case(scenario, plant)
    rec2, m2 = run_config(cfg, duration)
    rec3, m3, log = run_adaptive(cfg, plan.constraints, plan.grid, adaptation, duration)
    return cfg, (rec2, m2), (rec3, m3, log)


def test_paper_case_alg3_at_the_minimum_time_on_the_path():
    """Paper case (lab2, +5 % mass, paper gains): the robot within 1e-3 of f(sf) at <= 1.02 x
    3.130 s and max path error <= 2e-3 (issue 13; measured 1.0022x and 2.5e-5, against
    Algorithm 2's 1.086x and 9.2e-3), read from the executed q(t)."""
    from timescale.simulation.adaptive import Adaptation

    cfg, (rec2, m2), (rec3, m3, log) = _alg2_and_alg3(
        "paper-fig5", lambda m: m.with_scaled_inertia(1.05), Adaptation(), 8.0)
    t3 = _arrival(cfg.path, rec3)
    assert t3 is not None and t3 <= 1.02 * PAPER_MIN_TIME, t3
    pe3 = _brute_path_error(cfg.path, rec3.q).max()
    pe2 = _brute_path_error(cfg.path, rec2.q).max()
    assert pe3 <= 2e-3 and pe3 <= pe2, (pe3, pe2)
    # the estimate is the plant's: both scales +5 %, no added friction (it has the model's)
    final = dict(zip(log.names, log.estimate[-1]))
    assert np.allclose([final["scale_joint1"], final["scale_joint2"]], 0.05, atol=5e-4)
    assert abs(final["friction_joint1"]) <= 1e-4 and abs(final["friction_joint2"]) <= 1e-4
    # the torque the plant got stayed in its limits (clipped there) and the commanded one too
    assert (np.abs(rec3.tau_cmd) <= cfg.plant.torque_limits * (1 + 1e-9)).all()


@pytest.mark.parametrize("kg, bound", [(5.0, 0.02), (8.0, None)])
def test_ur5_payload_alg3(kg, bound):
    """ur5 + 5 kg payload (README gains): max path error <= 0.02 rad (measured 0.017; Algorithm
    2: 0.13 and it comes to rest 15 mrad off the end); + 8 kg: it arrives (issue 13)."""
    from timescale.simulation.adaptive import Adaptation

    cfg, (rec2, m2), (rec3, m3, log) = _alg2_and_alg3(
        "ur5-payload", lambda m: m.with_payload(kg, [0, 0.05, 0]),
        Adaptation(period=0.02, scales=False, payload_max=10.0), 3.0)
    assert _arrival(cfg.path, rec3) is not None, m3["end_reason"]
    assert abs(log.estimate[-1, 0] - kg) <= 0.01 * kg
    if bound is not None:
        pe3 = _brute_path_error(cfg.path, rec3.q).max()
        pe2 = _brute_path_error(cfg.path, rec2.q).max()
        assert pe3 <= bound and pe3 <= pe2, (pe3, pe2)


def test_lab2_half_again_heavier_alg3_follows_and_does_not_stall():
    """lab2 x1.5 mass: path error <= 5e-3 and no stall (issue 13; measured 1.3e-3 and
    1.003x the plant's minimum time; Algorithm 2: 0.126 and 1.20x)."""
    from timescale.simulation.adaptive import Adaptation

    cfg, (rec2, m2), (rec3, m3, log) = _alg2_and_alg3(
        "paper-fig5", lambda m: m.with_scaled_inertia(1.5), Adaptation(), 10.0)
    assert _arrival(cfg.path, rec3) is not None, m3["end_reason"]
    pe3 = _brute_path_error(cfg.path, rec3.q).max()
    assert pe3 <= 5e-3, pe3


@pytest.mark.parametrize("bad, match", [
    ({"period": 0.0}, "period"), ({"headroom": 1.2}, "headroom"),
    ({"payload_max": -1.0}, "payload_max"), ({"noise_std": float("nan")}, "noise_std")])
def test_bad_adaptation_settings_are_named(bad, match):
    from timescale.simulation.adaptive import Adaptation

    with pytest.raises(TimescaleError, match=match):
        Adaptation(**bad)


def test_alg3_needs_algorithm_2_and_computed_torque():
    from timescale.simulation.adaptive import Adaptation, run_adaptive

    cfg, plan = _case("paper-fig5", lambda m: m)
    for change, match in (({"controller": "feedforward-pd"}, "computed-torque"),
                          ({"loop": dataclasses.replace(cfg.loop, kind="alg1")}, "Algorithm 2")):
        with pytest.raises(TimescaleError, match=match):
            run_adaptive(dataclasses.replace(cfg, **change), plan.constraints, plan.grid,
                         Adaptation(), 1.0)


def test_over_the_example_sweeps_alg3_beats_alg2_at_the_plants_minimum_time():
    """Issue 13, over both shipped sweep specs (a subset of each, case by case through the
    sweep's own runner: the parametric plant, its own minimum time from the phase-plane
    sweeps): Algorithm 3 reaches the end, never with more path error than Algorithm 2 on
    the same plant, and within 1.05x of the plant's own minimum time.  Measured over the
    whole specs (timescale sweep paper-mass / ur5-payload): 36 and 60 plants, none worse,
    at most 1.006x and 1.006x."""
    from timescale.sweeps.case import run_batch
    from timescale.sweeps.spec import load_sweep_spec

    for name, pick in (("paper-mass", lambda c: round(c["inertia_scale"], 6) in
                        (0.8, 1.2, 1.5)),
                       ("ur5-payload", lambda c: c["payload_mass"] > 6.0)):
        spec = load_sweep_spec(name)
        keys = spec.keys()
        chosen = [(k, i, c) for i, (k, c) in enumerate(zip(keys, spec.cases))
                  if pick(c) and c["algorithm"] in ("alg2", "alg3")][:6]
        rows = run_batch(spec.scenario, chosen)
        by_plant: dict = {}
        for r in rows:
            plant = tuple(str(r[a]) for a in spec.axes if a != "algorithm")
            by_plant.setdefault(plant, {})[r["algorithm"]] = r
        assert len(by_plant) == 3, (name, list(by_plant))
        for plant, runs in by_plant.items():
            a2, a3 = runs["alg2"], runs["alg3"]
            assert a3["error"] is None and a3["reached_end"], (name, plant, a3["end_reason"])
            assert a3["max_path_error"] <= a2["max_path_error"], (name, plant)
            assert a3["time_ratio"] <= 1.05, (name, plant, a3["time_ratio"])
