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
unit = " or ".join(dict.fromkeys(true_plant.joint_units))   # lab2: V (eq. 25)
for label, run in (("Algorithm 2", alg2), ("Algorithm 3", alg3)):
    m = run.metrics
    print(f"{label}: robot at the end at {m['traversal_time']:.4f} s = "
          f"{m['traversal_time'] / own.traversal_time:.4f} x the true plant's minimum "
          f"time, max path error {m['max_path_error']:.2g} {unit}")
print("estimate:", {k: round(v, 6) for k, v in alg3.metrics["adaptation"]["estimate"].items()})
plot_adaptation(alg2, alg3, own.profile)

# %% [markdown]
# Against what the scenario file says the plant is (`inertia_scale = 1.05`): both
# estimated scales are 0.05 to 1e-3, the friction terms are nil to 1e-4; neither
# algorithm arrives before the true plant's own minimum time, and Algorithm 3 arrives
# earlier than Algorithm 2 and stays closer to the path.

# %%
error = load_scenario("paper-alg3").spec["plant"]["inertia_scale"] - 1.0
estimate = alg3.metrics["adaptation"]["estimate"]
for name, value in estimate.items():
    assert abs(value - (error if name.startswith("scale") else 0.0)) <= (
        1e-3 if name.startswith("scale") else 1e-4), (name, value)
t2, t3 = (run.metrics["traversal_time"] for run in (alg2, alg3))
assert own.traversal_time <= t3 < t2
np.testing.assert_array_less(alg3.metrics["max_path_error"], alg2.metrics["max_path_error"])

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

# %% [markdown]
# The payload the scenario file puts on the flange (5 kg, centre of mass 0.05 m along
# y): the estimated mass within 1 % of it, its first moment `m c_y` within 2 % of
# 0.25 kg m; Algorithm 3 stays closer to the path than Algorithm 2.

# %%
plant = load_scenario("ur5-payload-alg3").spec["plant"]
estimate = ur5_3.metrics["adaptation"]["estimate"]
mass = plant["payload_mass"]
assert abs(estimate["payload_m"] - mass) <= 0.01 * mass, estimate["payload_m"]
first = mass * plant["payload_com"][1]
assert abs(estimate["payload_mcy"] - first) <= 0.02 * first, estimate["payload_mcy"]
np.testing.assert_array_less(ur5_3.metrics["max_path_error"], ur5_2.metrics["max_path_error"])
