"""Both ends of the path in closed loop: the start without a lag, the end at rest.

With the exact model (plant = model) a run must follow its plan: the reference arrives
at ``sf`` and then holds ``s = sf, s' = s'' = 0``, so the robot comes to rest on
``f(sf)``, whatever the algorithm and whether the plan arrives at rest (``f'(sf) != 0``,
lab2's ellipse) or moving (``s' > 0`` where ``f'(sf) = 0``, the clamped splines); and
Algorithm 2, which slows down only when the reference lags its profile, must not read
the start as a lag.  Everything here is read from the simulated robot (``q``, ``q'``),
against ``f(sf)`` evaluated by the path, and from the plan's own traversal time.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from timescale import load_path, load_robot, plan, spline_path
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.simulation.closed_loop import rollout
from timescale.simulation.loop_config import LoopConfig
from timescale.simulation.metrics import path_error
from timescale.simulation.run import execute

CASES = {
    # robot, path, computed-torque gains (kp 1/s^2, kv 1/s)
    "lab2": (lambda: load_robot("lab2"), lambda: load_path("paper-ellipse"), (81.0, 18.0)),
    "planar2": (lambda: load_robot("planar2"),
                lambda: spline_path(np.array([[0.0, 0.3], [0.5, -0.4], [1.2, 0.2]]),
                                    name="planar2-three"), (400.0, 40.0)),
    "ur5": (lambda: load_robot("ur5", damping=0.5), lambda: load_path("ur5-demo"),
            (2500.0, 100.0)),
    "panda": (lambda: load_robot("panda"), lambda: load_path("panda-demo"), (2500.0, 100.0)),
}


@cache
def _planned(name: str):
    make_robot, make_path, gains = CASES[name]
    robot, path = make_robot(), make_path()
    return robot, path, plan(robot, path), gains


def _config(name: str, algorithm: str, mode: str) -> tuple[LoopConfig, object]:
    robot, path, p, (kp, kv) = _planned(name)
    cfg = LoopConfig.from_plan(p, robot, "computed-torque", Gains.of(kp, kv, robot.n),
                               SecondaryLoop(algorithm), mode=mode, dt=1e-3,
                               name=f"ends_{name}_{algorithm}_{mode}")
    return cfg, p


RUNS = ([(r, a, m) for r in ("lab2", "planar2") for a in ("nominal", "alg1", "alg2")
         for m in ("continuous", "sampled")]
        + [(r, a, "continuous") for r in ("ur5", "panda") for a in ("nominal", "alg1", "alg2")])


@pytest.mark.parametrize("name,algorithm,mode", RUNS)
def test_exact_model_comes_to_rest_on_the_end(name, algorithm, mode):
    cfg, p = _config(name, algorithm, mode)
    rec = rollout(cfg, int((1.3 * p.traversal_time + 1.0) / cfg.dt))
    f_end = cfg.path(cfg.path.sf)[0]
    arrived = np.flatnonzero(rec.s >= cfg.path.sf)
    assert arrived.size, f"the reference never reached sf (s ends at {rec.s[-1]!r})"
    # from arrival on the reference rests exactly on the end
    k = arrived[0]
    assert np.all(rec.s[k:] == cfg.path.sf) and np.all(rec.sdot[k:] == 0.0)
    assert np.all(rec.sddot[k:] == 0.0)
    # and the robot on f(sf): computed torque with the exact model settles there
    assert np.abs(rec.q[-1] - f_end).max() <= 1e-6
    assert np.abs(rec.qd[-1]).max() <= 1e-5


@pytest.mark.parametrize("name", [
    "lab2", "ur5",
    pytest.param("panda", marks=pytest.mark.xfail(strict=True, reason=(
        "measured +1.03 %: the plan brakes on its lower bound into a zero-inertia point of "
        "joint 2 (s = 0.475); the reference, a hair above that braking arc, cannot get back "
        "under it, the bounds conflict and Algorithm 2 reads the tracking error after as a "
        "model error; a plan with 0.5 % torque headroom arrives at +0.10 % "
        "(test_plan_with_headroom_executes_at_the_minimum_time)")))])
def test_algorithm2_exact_model_keeps_the_plans_time(name):
    """No lag at the start (f'(s0) = 0 on the clamped splines: the robot is at rest
    whatever s' is, and the reference starts on its profile): Algorithm 2 arrives within
    1 % of the plan (was +34 % on ur5-demo; measured +0.003 % ur5, +0.64 % lab2)."""
    cfg, p = _config(name, "alg2", "continuous")
    rec = rollout(cfg, int((1.3 * p.traversal_time + 0.2) / cfg.dt))
    arrival = rec.t[np.flatnonzero(rec.s >= cfg.path.sf)[0]]
    assert arrival == pytest.approx(p.traversal_time, rel=1e-2)
    assert rec.gamma.min() > 0.95  # measured 0.969 (lab2) to 0.997 (ur5); was 0.767
    # the robot follows the path: measured 3e-7 rad (ur5), 2.9e-3 (lab2), 1.4e-2 (panda)
    # - the last two where the reference crosses a zero-inertia point on the MVC, whose
    # bounds conflict for a few steps there (a hair above the MVC, the plant saturates)
    assert path_error(cfg.path, rec.q).max() < (1e-4 if name == "ur5" else 2e-2)


@pytest.mark.parametrize("name", ["lab2", "ur5", "panda"])
def test_plan_with_headroom_executes_at_the_minimum_time(name):
    """A plan made at 99.5 % of the torque limits, run by Algorithm 2 with the full
    limits (the exact model): the reference never meets a braking arc it cannot follow,
    arrives within 1 % of the full-limit plan's time (measured +0.28 % lab2, +0.24 % ur5,
    +0.10 % panda, against +0.61 / +0.003 / +1.03 % for the full-limit plan itself) and
    the robot stays on the path until the reference arrives (measured <= 4e-7, against
    2.9e-3 / 3e-7 / 1.4e-2).  After the arrival the robot brakes at the end off the plan:
    a clamped spline's end has f' = 0, so the plan arrives there with s' > 0 (the joints
    at rest but q'' = f'' s'^2 != 0), and how hard it brakes depends on the s' the
    reference arrives with - on panda-demo a 1 % overshoot of s' across the switch at
    s = 0.954 (RK4 at 1 ms over a jump of s'' from +68 to -15) that the 0.5 % headroom
    cannot take back: 3.5e-3 off the path after the stop, 3.5e-8 before it."""
    from timescale.planning.constraints import Limits

    robot, path, full, (kp, kv) = _planned(name)
    p = plan(robot, path, Limits(torque_scale=0.995))
    cfg = LoopConfig.from_plan(p, robot, "computed-torque", Gains.of(kp, kv, robot.n),
                               SecondaryLoop("alg2"), dt=1e-3, name=f"headroom_{name}")
    assert np.array_equal(cfg.scaler_limits, robot.torque_limits)  # the full limits on-line
    rec = rollout(cfg, int((1.3 * p.traversal_time + 0.2) / cfg.dt))
    k = np.flatnonzero(rec.s >= cfg.path.sf)[0]
    assert rec.t[k] <= 1.01 * full.traversal_time
    assert path_error(cfg.path, rec.q[:k]).max() <= 1e-5


def test_readme_payload_stays_stable():
    """The README's example: ur5-demo, an unmodelled 3 kg payload, README gains.
    Nominal execution leaves the path by radians; Algorithm 2 (bounds resolved to the
    nearest Pareto-optimal s'' where they conflict) stays within 0.15 rad (measured
    0.0995) and comes to rest near f(sf), offset by the payload's gravity."""
    robot, path, p, _ = _planned("ur5")
    plant = robot.with_payload(3.0, com=[0, 0.05, 0])
    nominal = execute(p, plant, algorithm="nominal", kp=2500, kv=100).metrics
    alg2 = execute(p, plant, algorithm="alg2", kp=2500, kv=100).metrics
    assert nominal["max_path_error"] > 1.0
    assert alg2["max_path_error"] < 0.15
    assert alg2["reference_arrival_time"] is not None
    assert alg2["end_reason"].startswith(("reached the end", "came to rest"))
    assert alg2["end_error"] < 0.02


def test_hold_records_the_robot_settling():
    """``execute(..., hold=H)``: the record goes on H seconds after the run ended, so a
    user sees the rest the metrics do not (the run ends within 1e-3 of the end point)."""
    robot, path, p, _ = _planned("ur5")
    run = execute(p, robot, algorithm="alg1", kp=2500, kv=100, hold=1.0)
    end = run.metrics["traversal_time"]
    assert run.record.t[-1] == pytest.approx(end + 1.0, abs=2e-3)
    assert np.abs(run.record.q[-1] - path(path.sf)[0]).max() <= 1e-6
    assert np.abs(run.record.qd[-1]).max() <= 1e-5


def test_reference_at_rest_next_to_the_end_arrives():
    """Frozen from the paper-mass sweep: lab2 at +28 % mass, the paper-fig5 loop
    (Algorithm 2, the paper's conflict rule).  Near the end the bounds allow no forward
    s'' at rest, and the reference used to wait 6e-5 short of sf for good (a stall)
    with the robot already 2e-5 from f(sf).  A reference at rest whose f(s) is within
    END_SNAP_Q of f(sf) is put on sf: the run reaches the end."""
    import dataclasses

    from timescale.simulation.run import run_config
    from timescale.simulation.scenario import build, load_scenario
    from timescale.tolerances import END_SNAP_Q

    cfg, _ = build(load_scenario("paper-fig5"))
    cfg = dataclasses.replace(cfg, plant=cfg.model.with_scaled_inertia(1.28), name="snap_q")
    # the snap distance holds what it says, on the path itself (not on the step's data)
    s = cfg.path.sf - np.linspace(0, cfg.end_snap_q, 50)
    assert np.abs(cfg.path(s)[0] - cfg.path(cfg.path.sf)[0]).max() <= END_SNAP_Q
    far = cfg.path.sf - 1.1 * cfg.end_snap_q
    assert np.abs(cfg.path(far)[0] - cfg.path(cfg.path.sf)[0]).max() > 0.95 * END_SNAP_Q
    rec, m = run_config(cfg, 8.0)
    assert m["end_reason"] == "reached the end", m["end_reason"]
    assert m["end_error"] <= 1e-3 and rec.s[-1] == cfg.path.sf
