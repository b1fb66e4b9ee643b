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

from timescale import Limits, execute, load_path, load_robot, plan
from timescale.app.plotting import plot_plan, plot_run

robot = load_robot("ur5", damping=0.0)
path = load_path("ur5-demo")
limits = Limits(acceleration=[12.0] * robot.n)
ours = plan(robot, path, limits)
print(f"timescale: T = {ours.traversal_time:.4f} s in {ours.solve_time * 1e3:.1f} ms, "
      f"dense max ratio {ours.check.max_ratio:.9f}")
plot_plan(ours)

# %%
try:
    import sys

    sys.path.insert(0, "../benchmarks")  # the toppra comparison lives with the benchmarks
    from toppra_reference import solve_toppra

    for N in (100, 1000):
        theirs = solve_toppra(robot, path, limits, grid=N)
        print(f"toppra N={N}: T = {theirs.traversal_time:.4f} s in "
              f"{theirs.solve_time * 1e3:.1f} ms")
except ImportError:
    print("toppra is not installed (pip install toppra)")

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
np.testing.assert_array_less(runs["alg2"].metrics["max_path_error"],
                             runs["nominal"].metrics["max_path_error"])
