"""On-line time scaling: the paper's cases, invariants of whole runs, and generated C
against the plain-Python reference loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from timescale import load_path, load_robot
from timescale.online.controllers import Gains
from timescale.online.reference_profile import ReferenceProfile
from timescale.online.scaling import SecondaryLoop, bounds_reference
from timescale.planning.planner import plan
from timescale.simulation.closed_loop import rollout
from timescale.simulation.loop_config import LoopConfig
from timescale.simulation.run import run_config, simulate
from timescale.simulation.scenario import ScenarioError, build, load_scenario
from timescale.simulation.twin import reference_run
from timescale.tolerances import END_REST_SPEED, END_TOLERANCE_Q


@pytest.fixture(scope="module")
def fig4():
    return simulate("paper-fig4")


@pytest.fixture(scope="module")
def fig5():
    return simulate("paper-fig5")


def test_bounds_closed_form():
    """eqs. (11)-(13) by hand: b1 = (2, -1, 0), b2 = (0.1, 0.2, 0.3), |tau| <= 1."""
    smin, smax = bounds_reference([2.0, -1.0, 0.0], [0.1, 0.2, 0.3], -np.ones(3), np.ones(3),
                                  np.full(3, 1e-12))
    # joint 1: s'' in [(-1 - 0.1)/2, (1 - 0.1)/2]; joint 2: [(1 - 0.2)/-1, (-1 - 0.2)/-1]
    assert smin == pytest.approx(max(-0.55, -0.8)) and smax == pytest.approx(min(0.45, 1.2))


def test_nominal_execution_leaves_the_path(fig4):
    m = fig4.metrics
    assert m["max_path_error"] > 0.1  # measured: 0.208 (of a path 0.8 wide)
    assert m["saturation_fraction"] > 0.5


def test_algorithm2_stays_on_the_path(fig4, fig5):
    m4, m5 = fig4.metrics, fig5.metrics
    assert m5["reached_end"]
    assert m5["max_path_error"] * 10 <= m4["max_path_error"]  # measured: 22x smaller
    true_min = plan(fig5.config.plant, fig5.config.path).traversal_time
    # slower than the nominal plan (the plant is heavier), but the reference arrives only
    # slightly after the true model's own minimum time (measured: +3.4 %); the robot then
    # settles onto f(sf) within 1e-3 (measured: traversal time +8.6 %)
    assert m5["plan_traversal_time"] < true_min < m5["reference_arrival_time"] < 1.06 * true_min
    assert m5["reference_arrival_time"] <= m5["traversal_time"] < 1.1 * true_min
    assert 0.8 < m5["min_gamma"] < 1.0


def test_algorithm1_follows_the_unfollowable_profile():
    result = simulate("paper-fig2")
    m, rec = result.metrics, result.record
    assert m["reached_end"] and m["max_path_error"] < 1e-6  # perfect model, no saturation
    # during each velocity transition (s = 0 and s = 3) one torque sits at its limit
    sat = np.abs(rec.tau_cmd) >= 0.2 * (1 - 1e-9)
    s = rec.s[:-1]
    for lo, hi in ((0.0, 0.3), (3.0, 3.3)):
        window = (s > lo) & (s < hi)
        assert (sat[window].sum(axis=1) >= 1).mean() > 0.5
    assert np.abs(rec.tau).max() <= 0.2 * (1 + 1e-12)


@pytest.mark.parametrize("name", ["paper-fig5", "paper-experiment", "ur5-payload"])
def test_run_invariants(name):
    """s never decreases; commanded torque within the limits wherever the bounds are
    consistent (Algorithm 2 saturates s'' to them); the run ends in bounded time."""
    result = simulate(name)
    rec = result.record
    assert np.all(np.diff(rec.s) >= 0)
    consistent = rec.sddot_min <= rec.sddot_max
    limit = result.config.model.torque_limits
    excess = np.abs(rec.tau_cmd[consistent]) / limit - 1
    assert excess.max() <= 1e-9
    m = result.metrics
    if name == "ur5-payload":
        # the unmodelled payload leaves a steady offset (no integral action): the run
        # ends when the robot comes to rest, and says so (measured 8.8 mrad)
        assert not m["reached_end"] and m["end_reason"].startswith("came to rest")
        assert END_TOLERANCE_Q < m["end_error"] < 0.02
        assert np.abs(rec.qd[-1]).max() <= END_REST_SPEED
    else:
        assert m["reached_end"] and m["end_error"] <= END_TOLERANCE_Q


def test_perfect_model_reproduces_the_nominal_trajectory():
    """No model error and 10 % torque headroom: gamma stays 1, the plan's time holds."""
    robot, path = load_robot("lab2"), load_path("paper-ellipse")
    from timescale.planning.constraints import Limits

    p = plan(robot, path, Limits(torque_scale=0.9))
    cfg = LoopConfig(robot, robot, path, ReferenceProfile.from_trajectory(p.trajectory),
                     "computed-torque", Gains.of(81, 18, 2), SecondaryLoop("alg2", 20, 1, 4, 0.05),
                     name="perfect")
    rec, m = run_config(cfg, 6.0)
    # gamma's filter integrates only the tiny lag of s' behind the tabulated profile
    # (linear interpolation, RK4 at 1 ms): measured 1 - 6e-5
    assert m["reached_end"] and m["min_gamma"] == pytest.approx(1.0, abs=1e-3)
    # the reference arrives at sf when the plan does (to the 1 ms step) and the robot,
    # following it exactly, is then within END_TOLERANCE_Q of f(sf)
    assert m["reference_arrival_time"] == pytest.approx(p.traversal_time, abs=2e-3)
    assert m["traversal_time"] == pytest.approx(p.traversal_time, abs=2e-3)
    assert m["saturation_fraction"] == 0.0


def _short(cfg, steps):
    c = rollout(cfg, steps)
    r = reference_run(cfg, steps)
    return c, r


@pytest.mark.parametrize("name,steps", [("paper-fig5", 1500), ("paper-experiment", 120),
                                        ("ur5-payload", 600)])
def test_generated_c_equals_python_reference(name, steps):
    cfg, _ = build(load_scenario(name))
    c, r = _short(cfg, steps)
    assert np.abs(c.z - r.z).max() <= 1e-10
    # outputs: equal infinities (no bound where every b1_i = 0), else within 1e-10
    assert np.array_equal(np.isinf(c.y), np.isinf(r.y))
    finite = np.isfinite(r.y)
    assert np.abs(c.y[finite] - r.y[finite]).max() <= 1e-10 * max(1.0, np.abs(r.y[finite]).max())


def test_generated_c_equals_reference_with_delay_noise_disturbance():
    cfg, _ = build(load_scenario("paper-experiment"))
    cfg = dataclasses.replace(cfg, delay=True, noise=(1e-4, 1e-3),
                              disturbance=np.array([0.01, -0.01]), name="noisy")
    c, r = _short(cfg, 100)
    assert np.abs(c.z - r.z).max() <= 1e-10


def test_time_limit_reported():
    cfg, _ = build(load_scenario("paper-fig5"))
    rec, m = run_config(cfg, 1.0)
    assert not m["reached_end"] and m["traversal_time"] is None
    assert m["end_reason"].startswith("time limit")


@pytest.mark.parametrize("text,message", [
    ("name = 'x'\n[robot]\nname='lab2'\n", "misses required key 'path'"),
    ("name = 'x'\nfoo = 1\n", "unknown key 'foo'"),
    ("name = 'x'\n[robot]\nname='lab2'\n[path]\nname='paper-ellipse'\n[controller]\n"
     "kind='computed-torque'\nkp=1\nkv=1\n[loop]\nalgorithm='alg2'\nalpah=1\n"
     "[simulation]\ndt=0.001\nduration=1\n", "[loop] has unknown key 'alpah'"),
    ("name = 'x'\n[robot]\nname='lab2'\n[path]\nname='paper-ellipse'\n[controller]\n"
     "kind='computed-torque'\nkp=1\nkv=1\n[loop]\nalgorithm='alg2'\n"
     "[simulation]\ndt='fast'\nduration=1\n", "[simulation] key 'dt' is 'fast'"),
])
def test_bad_scenarios(tmp_path, text, message):
    file = tmp_path / "bad.toml"
    file.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(file))
    assert message in str(err.value)


def test_reference_profile_reads_the_plans_own_cells():
    """The loop's CasADi profile equals the plan's cubic cells (numpy) at any s, nodes
    included: no resampled table in between."""
    p = plan(load_robot("ur5"), load_path("ur5-demo"))
    ref = ReferenceProfile.from_trajectory(p.trajectory)
    rng = np.random.default_rng(7)
    s = np.concatenate([rng.uniform(0, 1, 300), p.profile.s, [-0.1, 1.1]])
    fn = ref.function.map(s.size)
    sd, sdd = (np.array(v).reshape(-1) for v in fn(s[None, :]))
    sd_np, sdd_np = ref.at(np.clip(s, 0, 1))
    np.testing.assert_allclose(sd, sd_np, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sdd, sdd_np, rtol=1e-12, atol=1e-9)
    # and the profile is the trajectory's: s'' is (1/2) d(s'^2)/ds of the same cells
    # (the five-point stencil below is exact for cubics, up to round-off)
    mid = 0.5 * (p.profile.s[:-1] + p.profile.s[1:])
    d = p.profile.h / 8

    def x(v):
        return p.profile.x(v)[0]

    slope = (8 * (x(mid + d) - x(mid - d)) - (x(mid + 2 * d) - x(mid - 2 * d))) / (12 * d)
    np.testing.assert_allclose(ref.at(mid)[1], 0.5 * slope, rtol=1e-9, atol=1e-6)


def test_nominal_reference_follows_the_time_law():
    """Nominal execution integrates s'' = s''_n(s) (eq. 21, beta = 1): its s(t) is the
    profile's own inverse time law, to the RK4 integration error (dt = 1 ms)."""
    robot, path = load_robot("lab2"), load_path("paper-ellipse")
    p = plan(robot, path)
    cfg = LoopConfig(robot, robot, path, ReferenceProfile.from_trajectory(p.trajectory),
                     "computed-torque", Gains.of(81, 18, 2), SecondaryLoop("nominal"),
                     name="nominal-law")
    rec = rollout(cfg, int(p.traversal_time / cfg.dt) - 10)
    law = p.profile.s_at(rec.t)
    # RK4 at 1 ms loses O(dt^2 |jump of s"|) at each bang-bang switch: 2e-5 in s here
    assert np.abs(rec.s - law).max() < 5e-5
