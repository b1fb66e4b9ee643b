"""The nominal trajectory: consistent in time, saved and loaded, and re-simulated.

Re-simulation is the independent check: the robot's forward dynamics (ABA),
driven open-loop by the nominal torque tau(t), must reproduce q(t).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from timescale import TimescaleError, load_path, load_robot
from timescale.planning import plan
from timescale.trajectory import NominalTrajectory


@pytest.fixture(scope="module")
def lab2_plan():
    return plan(load_robot("lab2"), load_path("paper-ellipse"))


def test_time_law_consistent(lab2_plan):
    traj = lab2_plan.trajectory
    t = np.linspace(0, traj.duration, 4001)
    s, sd, sdd = traj.path_state(t)
    assert s[0] == 0 and s[-1] == pytest.approx(2 * np.pi, abs=1e-12)
    assert np.all(np.diff(s) >= -1e-15)
    # s(t) integrates s'(t): trapezoid on 4000 steps, O(dt^2)
    integral = np.concatenate([[0], np.cumsum(0.5 * (sd[1:] + sd[:-1]) * np.diff(t))])
    assert np.abs(integral - s).max() < 1e-5
    # t(s) of the profile inverts s(t)
    np.testing.assert_allclose(lab2_plan.profile.time_at(s[1:-1]), t[1:-1], atol=1e-9)


def test_resimulation_reproduces_the_motion(lab2_plan):
    """RK4 on m q'' + d q' = tau(t), tau sampled from the trajectory at every RK stage."""
    traj = lab2_plan.trajectory
    robot = lab2_plan.constraints.dynamics.robot
    T, steps = 1.0, 20000
    dt = T / steps
    tau = traj.sample(np.linspace(0, T, 2 * steps + 1)).tau  # at t_k and t_k + dt/2
    q = np.zeros(2)
    v = np.zeros(2)
    for k in range(steps):
        a, m, b = tau[2 * k], tau[2 * k + 1], tau[2 * k + 2]
        k1 = (v, robot.forward_dynamics(q, v, a))
        k2 = (v + 0.5 * dt * k1[1], robot.forward_dynamics(q + 0.5 * dt * k1[0],
                                                          v + 0.5 * dt * k1[1], m))
        k3 = (v + 0.5 * dt * k2[1], robot.forward_dynamics(q + 0.5 * dt * k2[0],
                                                          v + 0.5 * dt * k2[1], m))
        k4 = (v + dt * k3[1], robot.forward_dynamics(q + dt * k3[0], v + dt * k3[1], b))
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    ref = traj.sample(np.array([T]))
    # open loop, so errors grow with time; after 1 s (a third of the path, through one
    # bang-bang switch) position within 2e-6 rad, velocity within 1e-5 rad/s
    assert np.abs(q - ref.q[0]).max() < 2e-6
    assert np.abs(v - ref.qd[0]).max() < 1e-5


def test_velocity_profile_matches_profile(lab2_plan):
    traj = lab2_plan.trajectory
    s = np.linspace(0.1, 6.0, 50)
    sd, sdd = traj.velocity_profile(s)
    np.testing.assert_allclose(sd, lab2_plan.profile.sdot(s))
    np.testing.assert_allclose(sdd, lab2_plan.profile.sddot(s))


def test_npz_round_trip(lab2_plan, tmp_path):
    file = tmp_path / "plan.npz"
    lab2_plan.trajectory.save(file)
    loaded = NominalTrajectory.load(file)
    assert loaded.duration == lab2_plan.trajectory.duration
    assert loaded.metadata["robot"] == "lab2" and loaded.metadata["method"] == "phase-plane"
    assert set(loaded.metadata["versions"]) >= {"timescale", "casadi", "pinocchio"}
    t = np.linspace(0, loaded.duration, 301)
    a, b = loaded.sample(t), lab2_plan.trajectory.sample(t)
    np.testing.assert_allclose(a.s, b.s, atol=1e-12)
    np.testing.assert_allclose(a.q, b.q, atol=1e-5)
    # the loaded tau is interpolated in s from the stored table: close everywhere but at
    # the bang-bang switches, where tau jumps between table rows
    off = np.abs(a.tau - b.tau).max(axis=1) > 2e-3
    assert off.mean() < 0.02


def test_csv_rows_every_dt(lab2_plan, tmp_path):
    file = tmp_path / "plan.csv"
    lab2_plan.trajectory.save(file, dt=0.01)
    header = file.read_text().splitlines()[0].split(",")
    assert header == ["t", "s", "sdot", "sddot", "q1", "q2", "qd1", "qd2", "qdd1", "qdd2",
                      "tau1", "tau2"]
    data = np.loadtxt(file, delimiter=",", skiprows=1)
    np.testing.assert_allclose(np.diff(data[:-1, 0]), 0.01, atol=1e-9)
    assert data[-1, 0] == pytest.approx(lab2_plan.traversal_time, abs=1e-9)
    assert np.abs(data[:, 10:12]).max() <= 0.2 * (1 + 1e-6)


def test_bad_files(lab2_plan, tmp_path):
    with pytest.raises(TimescaleError, match=r"expected a .npz or .csv name"):
        lab2_plan.trajectory.save(tmp_path / "plan.txt")
    with pytest.raises(TimescaleError, match=r"dt -1"):
        lab2_plan.trajectory.save(tmp_path / "plan.csv", dt=-1)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nonsense")
    with pytest.raises(TimescaleError, match=r"is not a timescale trajectory file"):
        NominalTrajectory.load(bad)
    json.dumps(lab2_plan.summary())  # the report is JSON-serialisable


def test_csv_round_trip(lab2_plan, tmp_path):
    file = tmp_path / "plan.csv"
    lab2_plan.trajectory.save(file, dt=0.002)
    loaded = NominalTrajectory.load(file)
    assert loaded.metadata["robot"] == "lab2" and loaded.duration == pytest.approx(
        lab2_plan.traversal_time, abs=1e-9)
    t = np.linspace(0, loaded.duration, 101)
    a, b = loaded.sample(t), lab2_plan.trajectory.sample(t)
    np.testing.assert_allclose(a.s, b.s, atol=1e-5)  # table every 2 ms, cubic in t
    np.testing.assert_allclose(a.q, b.q, atol=1e-5)
