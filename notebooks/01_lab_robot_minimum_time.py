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
import numpy as np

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
# Checked against the paper's eq. (25), `m_i q_i'' + d_i q_i' = tau_i` with
# `m_i = 0.05`, `d_i = 0.0048`: along `f` that is `a1 = m f'`, `a2 = m f''`,
# `a3 = d f'`, `a4 = 0` (no gravity), to round-off.

# %%
M, D = 0.05, 0.0048                     # the paper's eq. (25)
f, fd, fdd = path(s)
for name, closed in (("a1", M * fd), ("a2", M * fdd), ("a3", D * fd), ("a4", 0 * fd)):
    np.testing.assert_allclose(getattr(c, name), closed, rtol=0, atol=1e-15)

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
# What the figure shows, checked without the planner:
#
# * the two switch points are the zero-inertia points `s = pi/2, 3 pi/2` of joint 2
#   (`f2' = 0`), where its torque is `m f2'' s'^2 = -0.04 s'^2` whatever `s''` is: the
#   limit 0.2 allows `s' = sqrt(5)` there (to the grid's resolution, 1e-4);
# * eq. (25) on the exported motion (`m q'' + d q'`, sampled every 0.1 ms) stays within
#   the limit 0.2 to 1e-6 of it, and reaches it (a bang-bang profile: within 1e-3).

# %%
points = nominal.profile.switch_points
np.testing.assert_allclose([p.s for p in points], [np.pi / 2, 3 * np.pi / 2], atol=1e-9)
np.testing.assert_allclose([p.sdot for p in points], np.sqrt(5.0), rtol=1e-4)
motion = nominal.trajectory.sample(np.arange(0.0, nominal.traversal_time, 1e-4))
ratio = np.abs(M * motion.qdd + D * motion.qd).max(axis=0) / 0.2
print("eq. (25) on the exported motion: max |tau_i| / 0.2 =", ratio)
assert np.all(ratio <= 1 + 1e-6) and np.all(ratio >= 1 - 1e-3)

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

# %% [markdown]
# Collocation approaches the phase-plane time from above (each N slower than the next:
# 1.2e-3 above it at N = 400), and once the O(1/N) term is removed the two agree to
# 2e-4, a fifth of that gap (what is left is collocation's O(1/N^2) and its limits held
# at the nodes only).

# %%
T = [times[N].traversal_time for N in (100, 200, 400)]
assert T[0] > T[1] > T[2] > nominal.traversal_time
gap = T[2] - nominal.traversal_time
assert abs(extrapolated - nominal.traversal_time) <= min(2e-4 * nominal.traversal_time, gap / 5)
