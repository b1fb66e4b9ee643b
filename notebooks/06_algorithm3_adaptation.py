# %% [markdown]
# # 6. Beyond the paper: Algorithm 3 learns the robot it drives
#
# Algorithm 2 keeps a wrong model on the path by slowing down; it never learns.
# Algorithm 3 (`timescale.simulation.adaptive`) does, every 50 ms: it estimates the model error
# from the measured motion and the commanded torque (recursive least squares), adopts
# the estimate in the computed-torque controller, and re-plans the rest of the path
# from where the reference is, with the estimated model; Algorithm 2 stays under it.
#
# The paper's case: lab2, both masses 5 % above the model, the paper's gains.

# %%
import numpy as np

from timescale import load_path, plan, simulate
from timescale.app.plotting import plot_adaptation
from timescale.simulation.scenario import build, load_scenario

alg2 = simulate("paper-fig5")                 # Algorithm 2 (the paper's Figure 5)
alg3 = simulate("paper-alg3")                 # the same plant, Algorithm 3
true_plant = build(load_scenario("paper-alg3"))[0].plant
own = plan(true_plant, load_path("paper-ellipse"))   # the physical limit
for label, run in (("Algorithm 2", alg2), ("Algorithm 3", alg3)):
    m = run.metrics
    print(f"{label}: robot at the end at {m['traversal_time']:.4f} s = "
          f"{m['traversal_time'] / own.traversal_time:.4f} x the true plant's minimum "
          f"time, max path error {m['max_path_error']:.2g} rad")
print("estimate:", alg3.metrics["adaptation"]["estimate"])
plot_adaptation(alg2, alg3, own.profile)

# %% [markdown]
# The estimate (both inertia scales, +5 %) settles within about 0.3 s; each re-plan
# (green) starts where the reference is and follows the true plant's own minimum-time
# profile (dotted) from there.  Below: the UR5 with a 5 kg payload the model does not
# know (the estimator fits a payload on the last link: mass, centre of mass, inertia).

# %%
ur5_2 = simulate("ur5-payload-alg3", "alg2")
ur5_3 = simulate("ur5-payload-alg3")
for label, run in (("Algorithm 2", ur5_2), ("Algorithm 3", ur5_3)):
    m = run.metrics
    print(f"{label}: {m['end_reason']}, max path error {m['max_path_error']:.3g} rad")
print({k: round(v, 4) for k, v in ur5_3.metrics["adaptation"]["estimate"].items()})
plot_adaptation(ur5_2, ur5_3)
np.testing.assert_array_less(alg3.metrics["max_path_error"], alg2.metrics["max_path_error"])
np.testing.assert_array_less(ur5_3.metrics["max_path_error"], ur5_2.metrics["max_path_error"])
