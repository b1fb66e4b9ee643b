"""The nominal trajectory: consistent in time, saved and loaded, and re-simulated.

Re-simulation is the independent check: the robot's forward dynamics (ABA),
driven open-loop by the nominal torque tau(t), must reproduce q(t).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from timescale import TimescaleError, load_path, load_robot
from timescale.planning.planner import plan
from timescale.planning.trajectory import NominalTrajectory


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
    """RK4 on m q'' + d q' = tau(t), the exported tau at every RK stage.

    The steps never straddle a node of the profile (where s'', hence tau, jumps at a
    bang-bang switch): the node times t_k are step boundaries, and each step reads tau
    from its own side of them.
    """
    traj = lab2_plan.trajectory
    prof = lab2_plan.profile
    robot = lab2_plan.constraints.dynamics.robot
    T = 1.0
    last = int(np.searchsorted(prof.t, T))
    q, v = traj.at_s(prof.s[:1]).q[0], traj.at_s(prof.s[:1]).qd[0]
    for k in range(last):
        t0, t1 = prof.t[k], prof.t[k + 1]
        n = max(1, int(np.ceil((t1 - t0) / 1e-4)))
        times = np.linspace(t0, t1, 2 * n + 1)
        s = prof.s_at(times)
        s[0], s[-1] = prof.s[k], prof.s[k + 1]
        tau = np.vstack([traj.at_s(s[:1], "right").tau, traj.at_s(s[1:-1]).tau,
                         traj.at_s(s[-1:], "left").tau])
        dt = (t1 - t0) / n
        for j in range(n):
            a, m, b = tau[2 * j], tau[2 * j + 1], tau[2 * j + 2]
            k1 = (v, robot.forward_dynamics(q, v, a))
            k2 = (v + 0.5 * dt * k1[1], robot.forward_dynamics(q + 0.5 * dt * k1[0],
                                                              v + 0.5 * dt * k1[1], m))
            k3 = (v + 0.5 * dt * k2[1], robot.forward_dynamics(q + 0.5 * dt * k2[0],
                                                              v + 0.5 * dt * k2[1], m))
            k4 = (v + dt * k3[1], robot.forward_dynamics(q + dt * k3[0], v + dt * k3[1], b))
            q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            v = v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    ref = traj.at_s(prof.s[last:last + 1], "left")
    # open loop, so errors grow with time; after a third of the path, through
    # bang-bang switches, position within 1e-8 rad, velocity within 1e-7 rad/s
    assert np.abs(q - ref.q[0]).max() < 1e-8
    assert np.abs(v - ref.qd[0]).max() < 1e-7


def test_velocity_profile_matches_profile(lab2_plan):
    traj = lab2_plan.trajectory
    s = np.linspace(0.1, 6.0, 50)
    sd, sdd = traj.velocity_profile(s)
    np.testing.assert_allclose(sd, lab2_plan.profile.sdot(s))
    np.testing.assert_allclose(sdd, lab2_plan.profile.sddot(s))


def test_npz_round_trip(lab2_plan, tmp_path):
    """The profile comes back bit for bit; with the robot, so does every exported number."""
    file = tmp_path / "plan.npz"
    lab2_plan.trajectory.save(file)
    loaded = NominalTrajectory.load(file)
    assert loaded.duration == lab2_plan.trajectory.duration
    assert loaded.metadata["robot"] == "lab2" and loaded.metadata["method"] == "phase-plane"
    assert set(loaded.metadata["versions"]) >= {"timescale", "casadi", "pinocchio"}
    a, b = loaded.profile, lab2_plan.profile
    for name in ("s", "xa", "xb", "da", "db", "mvc_s", "mvc_x", "t"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.switch_points == b.switch_points and a.binding == b.binding
    assert a.info["backoff"] == b.info["backoff"]
    t = np.linspace(0, loaded.duration, 301)
    exact = NominalTrajectory.load(file, lab2_plan.constraints.dynamics).sample(t)
    ref = lab2_plan.trajectory.sample(t)
    for name in ("s", "sdot", "sddot", "q", "qd", "qdd", "tau"):
        assert np.array_equal(getattr(exact, name), getattr(ref, name)), name
    # without the robot, q and tau are interpolated in s from the stored joint table
    # (4 rows per cell): close everywhere but at the bang-bang switches, where tau jumps
    approx = loaded.sample(t)
    np.testing.assert_allclose(approx.q, ref.q, atol=1e-5)
    off = np.abs(approx.tau - ref.tau).max(axis=1) > 2e-3
    assert off.mean() < 0.02


def test_csv_rows_every_dt(lab2_plan, tmp_path):
    file = tmp_path / "plan.csv"
    lab2_plan.trajectory.save(file, dt=0.01)
    header = file.read_text().splitlines()[0].split(",")
    assert header == ["t", "s", "sdot", "sddot"] + [f"{p}[joint{i}]" for p in
                                                    ("q", "qd", "qdd", "tau") for i in (1, 2)]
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
