"""The exported trajectory holds its limits, checked from the file alone.

``timescale plan --out F.csv --dt 1e-4`` writes one row every 0.1 ms.  From the
``q`` columns alone: central differences give ``q'`` and ``q''``; they must
agree with the file's own ``qd`` and ``qdd`` columns, and Pinocchio's inverse
dynamics of ``(q, q'_num, q''_num)`` (plus the viscous term) must stay within
the torque limits the file's metadata names.  Nothing of the planner is used.

Tolerances, and why:

* away from the profile's nodes, central differences agree with the columns to
  ``dt^2`` terms: for 95 % of the rows to 1e-5 (``q'``) and 1e-4 (``q''``) of the
  column's largest value (a column off by 1 %, as ``qdd`` was before this test,
  fails that);
* at a node ``s''`` may jump (a bang-bang switch), so ``q''`` jumps and ``q'`` has a
  kink; there a pointwise test would fail and means nothing.  But a central
  difference is the mean of ``q'`` over ``[t - dt, t + dt]``, and a second
  difference a hat-weighted mean of ``q''``: each lies within the range of the
  column's three samples, up to what ``q'`` and ``q''`` do between samples (1 % of
  one step's change of ``q'``, ``dt max|q''|``; 1e-4 of ``max|q''|``);
* torques: 1e-6 of the limit, the issue's target; the finite differences
  themselves add about 1e-7 (``dt^2 q''''`` through the mass matrix).
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from timescale import load_robot
from timescale.app.cli import main

DT = 1e-4


def _planar2_line(tmp_path):
    """50 inverse-kinematics waypoints of planar2 (l1 = 1, l2 = 0.8, elbow up) on a straight
    Cartesian line."""
    l1, l2 = 1.0, 0.8
    p = np.linspace([1.3, -0.4], [0.3, 1.1], 50)
    c2 = (np.sum(p**2, axis=1) - l1**2 - l2**2) / (2 * l1 * l2)
    q2 = np.arccos(c2)
    q1 = np.arctan2(p[:, 1], p[:, 0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    file = tmp_path / "line.csv"
    np.savetxt(file, np.column_stack([q1, q2]), delimiter=",", header="q1,q2", comments="")
    return str(file)


CASES = {
    "ur5 defaults": ("ur5", "ur5-demo", []),
    "panda defaults": ("panda", "panda-demo", []),
    "ur5 no velocity limits": ("ur5", "ur5-demo", ["--no-velocity-limits"]),
    "planar2 Cartesian line": ("planar2", "line", []),
    "lab2 paper": ("lab2", "paper-ellipse", []),
}


def _range_excess(numeric, column):
    """How far ``numeric[i]`` lies outside the range of ``column[i-1..i+1]`` (>= 0)."""
    lo = np.minimum(np.minimum(column[:-2], column[1:-1]), column[2:])
    hi = np.maximum(np.maximum(column[:-2], column[1:-1]), column[2:])
    return np.maximum(np.maximum(lo - numeric, numeric - hi), 0.0)


@pytest.mark.parametrize("case", list(CASES))
def test_exported_csv_holds_its_limits(case, tmp_path):
    robot_name, path, extra = CASES[case]
    if path == "line":
        path = _planar2_line(tmp_path)
    out = tmp_path / "plan.csv"
    assert main(["plan", "--robot", robot_name, "--path", path, "--out", str(out),
                 "--dt", str(DT), "--json", str(tmp_path / "report.json"), *extra]) == 0
    meta = json.loads((tmp_path / "plan.csv.json").read_text())
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    robot = load_robot(robot_name)
    n = robot.n
    t, q = data[:, 0], data[:, 4:4 + n]
    qd, qdd = data[:, 4 + n:4 + 2 * n], data[:, 4 + 2 * n:4 + 3 * n]
    # rows every DT up to the last, which is the traversal time itself
    assert np.abs(np.diff(t[:-1]) - DT).max() < 1e-12
    m = t.size - 1
    q, qd, qdd = q[:m], qd[:m], qdd[:m]
    qd_num = (q[2:] - q[:-2]) / (2 * DT)
    qdd_num = (q[2:] - 2 * q[1:-1] + q[:-2]) / DT**2
    for num, col, smooth in ((qd_num, qd, 1e-5), (qdd_num, qdd, 1e-4)):
        pointwise = np.abs(num - col[1:-1]).max(axis=1) / np.abs(col).max()
        assert np.quantile(pointwise, 0.95) <= smooth
    assert _range_excess(qd_num, qd).max() <= 1e-2 * DT * np.abs(qdd).max()
    assert _range_excess(qdd_num, qdd).max() <= 1e-4 * np.abs(qdd).max()
    model = robot.pinocchio_model
    data_pin = model.createData()
    qp = robot.to_pinocchio_configuration(q[1:-1])
    tau = np.array([pin.rnea(model, data_pin, qp[k], qd_num[k], qdd_num[k])
                    for k in range(qp.shape[0])]) + robot.damping * qd_num
    limits = np.asarray(meta["torque_limits"])
    assert np.abs(tau).max(axis=0).max() > 0.5 * limits.min()  # the plan uses its torques
    assert (np.abs(tau) / limits).max() <= 1 + 1e-6
    vmax = robot.limits.velocity
    if "--no-velocity-limits" not in extra and np.isfinite(vmax).any():
        finite = np.isfinite(vmax)
        assert (np.abs(qd_num[:, finite]) / vmax[finite]).max() <= 1 + 1e-6
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["max_torque_ratio"] <= 1 + 1e-6 and report["warnings"] == []
