"""Faults in closed loop: each run's numbers against a stated bound, the generated C
against the plain-Python twin (1e-10), and no NaN.

Bounds are the measured values with about 2x room (written beside each); a run that
cannot follow the path must say so (``end_reason``), not hang until its time limit.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest

from timescale import load_path, load_robot, plan
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.simulation.closed_loop import disturbance_inputs, rollout
from timescale.simulation.loop_config import LoopConfig
from timescale.simulation.run import run_config
from timescale.simulation.scenario import build, load_scenario
from timescale.simulation.twin import reference_run


@cache
def _lab():
    robot = load_robot("lab2")
    return robot, plan(robot, load_path("paper-ellipse"))


@cache
def _ur5():
    robot = load_robot("ur5", damping=0.5)
    return robot, plan(robot, load_path("ur5-demo"))


def _lab_cfg(plant=None, controller="computed-torque", gains=(81.0, 18.0), **kw):
    robot, p = _lab()
    return LoopConfig.from_plan(p, robot if plant is None else plant(robot), controller,
                                Gains.of(*gains, 2), SecondaryLoop("alg2"), **kw)


def _ur5_cfg(plant=None, controller="computed-torque", gains=(2500.0, 100.0), **kw):
    robot, p = _ur5()
    return LoopConfig.from_plan(p, robot if plant is None else plant(robot), controller,
                                Gains.of(*gains, 6), SecondaryLoop("alg2"), **kw)


def _scenario(scenario, **changes):
    return dataclasses.replace(build(load_scenario(scenario))[0], **changes)


# name: (config, max path error bound or None for "must report a stall", measured)
FAULTS = {
    "torque disturbance step (lab2, 2.5 % of the limit from t = 1 s)": (
        lambda: _lab_cfg(disturbance=np.array([0.005, -0.005]), disturbance_from=1.0,
                         name="fault_step"), 0.1, "measured 0.050; rests 1.3 mrad off f(sf)"),
    "torque disturbance step (lab2, 5 % of the limit from t = 1 s)": (
        lambda: _lab_cfg(disturbance=np.array([0.01, -0.01]), disturbance_from=1.0,
                         name="fault_step_5"), 0.15,
        "measured 0.076: at rest 7e-5 short of sf, where the bounds allow no s'' > 0, the "
        "reference is put on sf (END_SNAP_Q; it stalled there before); rests 2.5 mrad off"),
    "measurement noise (sampled experiment)": (
        lambda: _scenario("paper-experiment", noise=(1e-4, 1e-3), name="fault_noise"), 0.04,
        "measured 0.019"),
    "one-sample delay (paper-experiment-delay)": (
        lambda: build(load_scenario("paper-experiment-delay"))[0], 0.15, "measured 0.078"),
    "actuator limits 20 % below the model's (lab2)": (
        lambda: _lab_cfg(lambda r: r.with_torque_limits(0.8 * r.torque_limits),
                         name="fault_lim_lab2"), 0.02, "measured 0.0089"),
    "actuator limits 30 % below the model's (ur5)": (
        lambda: _ur5_cfg(lambda r: r.with_torque_limits(0.7 * r.torque_limits),
                         name="fault_lim_ur5"), 0.12, "measured 0.063"),
    "feedforward-PD, 5 % heavier (lab2)": (
        lambda: _lab_cfg(lambda r: r.with_scaled_inertia([1.05, 1.05]), "feedforward-pd",
                         (5.0, 0.5), name="fault_ffpd_lab2"), 0.05, "measured 0.026"),
    "feedforward-PD, exact model (ur5)": (
        lambda: _ur5_cfg(None, "feedforward-pd", (2000.0, 40.0), name="fault_ffpd_ur5"),
        1.5e-3, "measured 7.9e-4 (grid 1000; 2.4e-4 before the round loop refined more "
                "cells: across grids 900-1300, 1.1e-5 to 7.9e-4 - the error rides on where "
                "the plan's switches fall near the zero-inertia point at s = 0.7557, the "
                "plan itself holds its limits to 1 + 1e-9 at every one); kp 20000, kv 400 "
                "'stalled' here: unstable at 1 ms (the wrist's 0.017 kg m^2 against kv), "
                "RK4 chattering at the torque limits - refused now, "
                "tests/test_step_faults.py"),
    "payload the lab robot cannot carry (lab2 + 1 kg)": (
        lambda: _lab_cfg(lambda r: r.with_payload(1.0), name="fault_stall"), None,
        "stalls at s = 1.79"),
    "a 2 kg payload picked up at s = 0.5 (ur5)": (
        lambda: _ur5_cfg(None, plant_switch=(0.5, _ur5()[0].with_payload(2.0, com=[0, 0.05, 0])),
                         name="fault_switch"), 0.17, "measured 0.085"),
    "viscous friction 2x the model's (ur5)": (
        lambda: _ur5_cfg(lambda r: r.with_friction(1.0), name="fault_friction"), 0.06,
        "measured 0.029"),
}


@pytest.mark.parametrize("name", list(FAULTS))
def test_fault(name):
    make, bound, note = FAULTS[name]
    cfg = make()
    duration = 10.0
    rec, m = run_config(cfg, duration)
    assert np.isfinite(rec.z).all() and np.isfinite(rec.y[:, :2 * cfg.n]).all()
    if bound is None:  # the run must report where it stalled, and stop there
        assert m["end_reason"].startswith("stalled at s = "), (m["end_reason"], note)
        assert rec.t[-1] < duration - 1.0
        stalled_at = float(m["end_reason"].split("s = ")[1].split(":")[0])
        assert stalled_at == pytest.approx(rec.s[-1], abs=1e-5)
    else:
        assert m["reference_arrival_time"] is not None, m["end_reason"]
        assert m["max_path_error"] <= bound, (m["max_path_error"], note)
    # the generated C against the plain-Python twin, with the fault's inputs, step by
    # step from the states of the C run (a run near a stall switches branches of sat and
    # of the conflict rule, and amplifies round-off from one step to the next: seen, a
    # 2e-16 difference grew to 0.15 in 150 steps)
    steps = 150
    w = disturbance_inputs(cfg, steps)
    if cfg.disturbance is not None:  # the step inside the compared window
        w = np.zeros_like(w)
        w[steps // 2:, 2 * cfg.n:] = cfg.disturbance
    c = rollout(cfg, steps, w=w)
    for k in range(0, steps, 10):
        r = reference_run(cfg, 1, z0=c.z[k], w=w[k:k + 1])
        assert np.abs(c.z[k + 1] - r.z[1]).max() <= 1e-10 * max(1.0, np.abs(r.z[1]).max())
        finite = np.isfinite(r.y[0])
        assert np.array_equal(finite, np.isfinite(c.y[k]))
        assert np.abs(c.y[k][finite] - r.y[0][finite]).max() <= 1e-10 * max(
            1.0, np.abs(r.y[0][finite]).max())


def test_delay_scenario_gains_stable_under_delay():
    """The delay scenario's gains against the closed form: per joint, computed torque
    makes the error a double integrator; with the torque held over h and the PD acting
    on the measurement one sample old, the error's update matrix must have spectral
    radius < 1."""
    cfg = build(load_scenario("paper-experiment-delay"))[0]
    h = cfg.dt
    assert cfg.delay and cfg.mode == "sampled"
    for kp, kv in zip(cfg.gains.kp, cfg.gains.kv):
        A = np.array([[1, h, -h * h / 2 * kp, -h * h / 2 * kv],
                      [0, 1, -h * kp, -h * kv],
                      [1, 0, 0, 0],
                      [0, 1, 0, 0]])
        assert np.abs(np.linalg.eigvals(A)).max() < 0.99


def test_payload_switch_happens_where_asked():
    """Exact model up to s = 0.5, a 2 kg payload after: the path error is the exact
    model's (4e-8 measured) before, and the payload's (0.085) after."""
    from timescale.simulation.metrics import path_error

    cfg = FAULTS["a 2 kg payload picked up at s = 0.5 (ur5)"][0]()
    rec, _ = run_config(cfg, 10.0)
    pe = path_error(cfg.path, rec.q)
    assert pe[rec.s < 0.5].max() < 1e-6
    assert pe[rec.s >= 0.5].max() > 1e-2
