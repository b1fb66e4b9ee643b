# %% [markdown]
# # 2. Algorithm 1 on an unfollowable profile (the paper's Figure 2), and a sweep of alpha
#
# The nominal velocity profile jumps (2.1 to 0.7 at `s = 3`): its path
# acceleration is infinite there.  Algorithm 1 (eq. 22) tracks the profile with
# `s'' = sat(beta s''_n + alpha/2 (s'_n^2 - s'^2))`, the saturation at the
# on-line torque bounds (eqs. 10-13), so the robot stays on the path and one
# torque sits at its limit during each transition.

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from timescale.app.plotting import plot_run
from timescale.online.scaling import SecondaryLoop
from timescale.simulation.run import run_config, simulate
from timescale.simulation.scenario import build, load_scenario

result = simulate("paper-fig2")
print({k: round(v, 6) if isinstance(v, float) else v for k, v in result.summary().items()})
plot_run(result)

# %% [markdown]
# Checked from the recorded motion alone: its distance to the ellipse (the closed form
# `f1 = 0.4 (1 - cos s)`, `f2 = 0.8 sin s`, its nearest point by Newton's method) is the
# reported path error, to 1e-3 of it or 1e-10; the applied torques
# never exceed the limit 0.2 V, and one of them sits at it in each transition (the start
# from rest up to 2.1, and the jump down to 0.7 at `s = 3`).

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


def ellipse(u):
    """f, f', f'' of the paper's ellipse at u (N,)."""
    c, s = np.cos(u), np.sin(u)
    return (np.column_stack([0.4 * (1 - c), 0.8 * s]), np.column_stack([0.4 * s, 0.8 * c]),
            np.column_stack([0.4 * c, -0.8 * s]))


rec = result.record
error = distance_to_curve(ellipse, 0.0, 2 * np.pi, rec.q)
np.testing.assert_allclose(error.max(), result.metrics["max_path_error"], rtol=1e-3, atol=1e-10)
torque = np.abs(rec.tau).max(axis=1) / 0.2          # per step, the larger joint's
assert torque.max() <= 1 + 1e-9
for lo, hi in ((0.0, 0.5), (3.0, 3.5)):             # the two transitions, in s
    step = (rec.s[:-1] >= lo) & (rec.s[:-1] < hi)
    assert torque[step].max() >= 1 - 1e-9, (lo, hi, torque[step].max())

# %% [markdown]
# A sweep of `alpha`: larger values track the profile more tightly (time
# constant `1/alpha` in `s`), within the same torque bounds.

# %%
cfg, _ = build(load_scenario("paper-fig2"))
fig, ax = plt.subplots(figsize=(7, 3.5))
s = np.linspace(0, 2 * np.pi, 500)
ax.plot(s, cfg.profile.at(s)[0], color="0.5", lw=2, label="s'_n")
rates = {}
for alpha in (5.0, 15.0, 30.0, 60.0):
    run = dataclasses.replace(cfg, loop=SecondaryLoop("alg1", alpha, 0.0), name=f"a{alpha:g}")
    rec, m = run_config(run, 12.0)
    ax.plot(rec.s, rec.sdot, label=f"alpha = {alpha:g}: path error {m['max_path_error']:.1e}")
    # on (3, 5] the profile is flat (s'_n = 0.7): where eq. (22) is not saturated,
    # d(s'^2)/ds = 2 s'' / 1 = alpha (0.49 - s'^2), so |s'^2 - 0.49| decays as exp(-alpha s)
    gap = np.abs(rec.sdot**2 - 0.49)
    flat = (rec.s > 3.0) & (rec.s < 5.0) & (gap > 1e-6) & (gap < 1e-2)
    rates[alpha] = -np.polyfit(rec.s[flat], np.log(gap[flat]), 1)[0]
ax.set_xlabel("s")
ax.set_ylabel("s'")
ax.legend(fontsize=8)
print("decay rates of |s'^2 - s'_n^2| in s:", {a: round(float(r), 4) for a, r in rates.items()})

# %% [markdown]
# The time constant in `s` is `1/alpha`, as eq. (22) says: each run's decay rate on the
# flat stretch, fitted from its recorded `s'`, is its `alpha` to 1e-3 (measured: to five
# digits; the fit spans the gap from 1e-2 to 1e-6, where the saturation has let go and
# round-off has not begun).

# %%
for alpha, rate in rates.items():
    assert abs(rate - alpha) <= 1e-3 * alpha, (alpha, rate)
