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
# A sweep of `alpha`: larger values track the profile more tightly (time
# constant `1/alpha` in `s`), within the same torque bounds.

# %%
cfg, _ = build(load_scenario("paper-fig2"))
fig, ax = plt.subplots(figsize=(7, 3.5))
s = np.linspace(0, 2 * np.pi, 500)
ax.plot(s, cfg.profile.at(s)[0], color="0.5", lw=2, label="s'_n")
for alpha in (5.0, 15.0, 30.0, 60.0):
    run = dataclasses.replace(cfg, loop=SecondaryLoop("alg1", alpha, 0.0), name=f"a{alpha:g}")
    rec, m = run_config(run, 12.0)
    ax.plot(rec.s, rec.sdot, label=f"alpha = {alpha:g}: path error {m['max_path_error']:.1e}")
ax.set_xlabel("s")
ax.set_ylabel("s'")
ax.legend(fontsize=8)
