# %% [markdown]
# # 1. The lab robot: projection, admissible region, phase-plane vs collocation
#
# Dahl & Nielsen's decoupled two-link lab robot (eq. 25) along the elliptic path
# `f1 = 0.4 (1 - cos s)`, `f2 = 0.8 sin s`.  We project its dynamics onto the
# path (eq. 2), look at the admissible region of the `s`-`s'` plane, plan the
# minimum-time trajectory with the phase-plane method and cross-check it with
# direct collocation.  To adapt it: change `ROBOT` and `PATH` (any URDF file, any
# CSV of waypoints).

# %%
import matplotlib.pyplot as plt

from timescale import load_path, load_robot, plan, project
from timescale.app.plotting import plot_plan
from timescale.planning.collocation import cross_check, plan_collocation

ROBOT, PATH = "lab2", "paper-ellipse"
robot, path = load_robot(ROBOT), load_path(PATH)
dyn = project(robot, path)
s = path.grid(400)
c = dyn.sample(s)

# %% [markdown]
# `a1(s)` (the inertia along the path) vanishes where a joint's `f_i'(s) = 0`:
# the paper's five zero-inertia points at `s = 0, pi/2, pi, 3 pi/2, 2 pi`.

# %%
fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
for i in range(robot.n):
    ax[0].plot(s, c.a1[:, i], label=f"a1_{i + 1}")
    ax[1].plot(s, c.a2[:, i], label=f"a2_{i + 1}")
for a in ax:
    a.axhline(0, color="k", lw=0.5)
    a.legend()
    a.set_xlabel("s")
ax[0].set_title("a1(s) = M f'")
ax[1].set_title("a2(s) = M f'' + c(f, f')")

# %% [markdown]
# The minimum-time plan (the paper's Figure 3), re-checked densely through
# Pinocchio: `max_torque_ratio` is the largest `|tau_i| / tau_max_i` on a grid
# ten times finer than the planner's.

# %%
nominal = plan(robot, path)
print(f"traversal time {nominal.traversal_time:.5f} s, planned in "
      f"{nominal.solve_time * 1e3:.1f} ms, dense max |tau|/tau_max = "
      f"{nominal.check.max_torque_ratio:.9f}")
for p in nominal.profile.switch_points:
    print(f"switch point at s = {p.s:.4f}, s' = {p.sdot:.4f} ({p.kind})")
plot_plan(nominal)

# %% [markdown]
# Direct collocation (CasADi + IPOPT) converges to the same time from above as
# O(1/N); Richardson extrapolation in N removes the leading error.

# %%
times = {}
for N in (100, 200, 400):
    times[N] = plan_collocation(nominal.constraints, N, warm_start=nominal.profile)
    print(f"collocation N={N}: T = {times[N].traversal_time:.5f} s")
extrapolated = 2 * times[400].traversal_time - times[200].traversal_time
print(f"extrapolated: {extrapolated:.5f} s, phase-plane: {nominal.traversal_time:.5f} s, "
      f"relative difference {(extrapolated - nominal.traversal_time) / nominal.traversal_time:.1e}")
print(cross_check(nominal.profile, times[400]).as_dict())
