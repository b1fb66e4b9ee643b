# %% [markdown]
# # 4. A URDF arm: the UR5 along waypoints, against toppra, with a payload error
#
# Load the UR5 from example-robot-data (through Pinocchio), plan along a spline
# through five waypoints with torque, velocity and acceleration limits, compare
# with toppra (friction off: toppra has no viscous term), then execute on a
# robot carrying an unmodelled 3 kg payload.  To adapt: `load_robot("my.urdf")`
# and `load_path("my_waypoints.csv")`.

# %%
import numpy as np
import pinocchio as pin

from timescale import Limits, execute, load_path, load_robot, plan
from timescale.app.plotting import plot_plan, plot_run

robot = load_robot("ur5", damping=0.0)
path = load_path("ur5-demo")
limits = Limits(acceleration=[12.0] * robot.n)
ours = plan(robot, path, limits)
print(f"timescale: T = {ours.traversal_time:.4f} s in {ours.solve_time * 1e3:.1f} ms, "
      f"dense max ratio {ours.check.max_ratio:.9f}")
plot_plan(ours)

# %% [markdown]
# The exported motion, sampled every 0.1 ms, through Pinocchio's own inverse dynamics:
# no torque, joint velocity or acceleration above its limit by more than 1e-6 of it.

# %%
motion = ours.trajectory.sample(np.arange(0.0, ours.traversal_time, 1e-4))
model = robot.pinocchio_model
data = model.createData()
tau = np.array([pin.rnea(model, data, q, v, a)
                for q, v, a in zip(motion.q, motion.qd, motion.qdd)])
ratios = {"torque": np.abs(tau).max(axis=0) / robot.torque_limits,
          "velocity": np.abs(motion.qd).max(axis=0) / robot.limits.velocity,
          "acceleration": np.abs(motion.qdd).max(axis=0) / 12.0}
print({k: round(float(v.max()), 9) for k, v in ratios.items()})
assert all(v.max() <= 1 + 1e-6 for v in ratios.values())

# %%
try:
    import sys

    sys.path.insert(0, "../benchmarks")  # the toppra comparison lives with the benchmarks
    from toppra_reference import solve_toppra

    toppra = {}
    for N in (100, 1000, 2000):
        theirs = solve_toppra(robot, path, limits, grid=N)
        toppra[N] = theirs.traversal_time
        print(f"toppra N={N}: T = {theirs.traversal_time:.4f} s in "
              f"{theirs.solve_time * 1e3:.1f} ms")
except ImportError:
    toppra = None
    print("toppra is not installed (pip install toppra)")

# %% [markdown]
# toppra's time converges to the optimum as 1/N from above (once N is in the hundreds:
# `tests/test_planner_properties.py`), so `2 T(2000) - T(1000)` removes its leading
# error: our time is below toppra's at N = 1000 and not below that extrapolation by more
# than 0.05 %, what is left of toppra's own error.

# %%
if toppra is not None:
    optimum = 2 * toppra[2000] - toppra[1000]
    print(f"toppra extrapolated: {optimum:.5f} s, timescale {ours.traversal_time:.5f} s")
    assert optimum * (1 - 5e-4) <= ours.traversal_time < toppra[1000]

# %% [markdown]
# Execution on the true robot (3 kg more at the flange), computed torque with
# `kp = 2500, kv = 100`: nominal execution saturates and leaves the path;
# Algorithm 2 slows down where the torque runs out.

# %%
robot_f = load_robot("ur5", damping=0.5)
nominal = plan(robot_f, path)
plant = robot_f.with_payload(3.0, com=[0.0, 0.05, 0.0])
runs = {kind: execute(nominal, plant, algorithm=kind, kp=2500, kv=100)
        for kind in ("nominal", "alg2")}
for kind, run in runs.items():
    m = run.metrics
    print(f"{kind}: max path error {m['max_path_error']:.4f} rad, traversal time "
          f"{m['traversal_time']}, saturated {m['saturation_fraction']:.0%}")
plot_run(runs["alg2"])

# %% [markdown]
# Each run's path error from its recorded joints alone: the distance of `q(t)` to the
# spline (its nearest point by Newton's method) is the reported one to 1e-6;
# Algorithm 2 stays at least ten times closer than nominal execution.

# %%
def distance_to_curve(curve, s0, sf, q, coarse=1001, steps=6):
    """The distance of each row of q (N, n) to the curve on [s0, sf]; ``curve(u)`` gives
    f, f', f'' (each (K, n)).  The nearest of ``coarse`` points, then Newton's method on
    |q - f(s)|^2 (to round-off in a few steps), keeping whichever is nearer."""
    u = np.linspace(s0, sf, coarse)
    points = curve(u)[0]
    near = np.concatenate([np.argmin(((points - x[:, None]) ** 2).sum(axis=2), axis=1)
                           for x in np.array_split(q, max(1, len(q) // 500))])
    best = np.linalg.norm(points[near] - q, axis=1)
    s = u[near]
    for _ in range(steps):
        f, fd, fdd = curve(s)
        r = q - f
        slope, curvature = -(r * fd).sum(axis=1), (fd * fd).sum(axis=1) - (r * fdd).sum(axis=1)
        s = np.clip(s - slope / np.where(curvature > 0, curvature, np.inf), s0, sf)
    return np.minimum(best, np.linalg.norm(curve(s)[0] - q, axis=1))


error = {kind: distance_to_curve(path, path.s0, path.sf, run.record.q).max()
         for kind, run in runs.items()}
for kind, run in runs.items():
    np.testing.assert_allclose(error[kind], run.metrics["max_path_error"], rtol=1e-6)
assert 10 * error["alg2"] < error["nominal"]
