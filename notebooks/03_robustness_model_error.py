# %% [markdown]
# # 3. Robustness: nominal execution vs Algorithm 2 under mass errors
#
# The minimum-time plan uses all the torque, so any model error makes it
# unfollowable.  We sweep the true masses from -20 % to +50 % of the model and
# compare nominal execution with Algorithms 1 and 2 (`beta = 1, alpha = 20, k = 4,
# a = 0.05`): the path error, and the traversal time against the true model's
# own minimum time (the lower bound).

# %%
import dataclasses

import matplotlib.pyplot as plt

from timescale import plan
from timescale.scenario import build, load_scenario
from timescale.simulation import run_config

cfg, nominal_plan = build(load_scenario("paper-fig5"))
errors = [-0.20, -0.10, 0.0, 0.05, 0.10, 0.20, 0.50]
rows = []
for e in errors:
    plant = cfg.model.with_scaled_inertia(1 + e)
    lower = plan(plant, cfg.path).traversal_time
    out = {"error": e, "true minimum time": lower}
    for kind in ("nominal", "alg1", "alg2"):
        run = dataclasses.replace(cfg, plant=plant, loop=dataclasses.replace(cfg.loop, kind=kind),
                                  name=f"robust_{kind}_{e:+.2f}")
        _, m = run_config(run, 8.0)
        out[kind] = m
    rows.append(out)
    t2 = out["alg2"]["traversal_time"]
    print(f"mass error {e:+.0%}: path error nominal {out['nominal']['max_path_error']:.4f}, "
          f"Algorithm 1 {out['alg1']['max_path_error']:.4f}, "
          f"Algorithm 2 {out['alg2']['max_path_error']:.4f}; time Algorithm 2 "
          f"{'not reached' if t2 is None else f'{t2:.3f} s'}, true minimum {lower:.3f} s")

# %%
fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
x = [100 * r["error"] for r in rows]
ax[0].semilogy(x, [r["nominal"]["max_path_error"] for r in rows], "o-", label="nominal")
ax[0].semilogy(x, [r["alg1"]["max_path_error"] for r in rows], "^-", label="Algorithm 1")
ax[0].semilogy(x, [r["alg2"]["max_path_error"] for r in rows], "s-", label="Algorithm 2")
ax[0].set_xlabel("mass error [%]")
ax[0].set_ylabel("max path error")
ax[0].legend()
ax[1].plot(x, [r["alg2"]["traversal_time"] or float("nan") for r in rows], "s-",
           label="Algorithm 2")
ax[1].plot(x, [r["true minimum time"] for r in rows], "k--", label="true model's minimum time")
ax[1].axhline(nominal_plan.traversal_time, color="0.5", lw=0.8, label="nominal plan")
ax[1].set_xlabel("mass error [%]")
ax[1].set_ylabel("traversal time [s]")
ax[1].legend(fontsize=8)
