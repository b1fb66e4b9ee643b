# %% [markdown]
# # 3. Robustness: nominal execution vs Algorithms 1, 2 and 3 under mass errors
#
# The minimum-time plan uses all the torque, so any model error makes it
# unfollowable.  The sweep spec `models/sweeps/paper-mass.toml` runs the paper's
# case (lab2 along the ellipse, the paper-fig5 loop: `beta = 1, alpha = 20, k = 4,
# a = 0.05`) with the true masses from -20 % to +50 % of the model, for nominal
# execution and Algorithms 1, 2 and 3: 144 closed-loop runs on a local Dask cluster,
# one compiled loop for every plant, each case also planning its plant's own
# minimum time (the physical limit).  The results are a Parquet dataset; everything
# below reads it.  The same from a shell: `timescale sweep paper-mass`.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pyarrow.parquet as pq

from timescale.sweeps.campaign import run_sweep
from timescale.sweeps.report import format_table, path_error_unit, summary_head, summary_rows
from timescale.sweeps.spec import load_sweep_spec

spec = load_sweep_spec("paper-mass")
out = Path(tempfile.mkdtemp()) / "paper-mass"
outcome = run_sweep(spec, out, workers=2, progress=False)
print(f"{outcome.ran} cases on {outcome.workers} workers in {outcome.wall_time:.1f} s")
unit = path_error_unit(spec)    # lab2: V (its signals are volts, the paper's eq. 25)
print(format_table(summary_head(unit), summary_rows(pq.read_table(out / "results"), "alg2")))

# %% [markdown]
# One row per case: its inputs, its metrics, how it ended, its wall time and the
# library versions.  Read with pyarrow (or pandas, polars, DuckDB).

# %%
table = pq.read_table(out / "results").sort_by("case_index")
cols = table.to_pydict()
print(table.num_rows, "rows;", ", ".join(table.column_names[:12]), "...")

# %%
labels = {"nominal": "nominal", "alg1": "Algorithm 1", "alg2": "Algorithm 2",
          "alg3": "Algorithm 3"}
fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
scale = np.array(cols["inertia_scale"])
algs = np.array(cols["algorithm"])
for alg, marker in zip(labels, "o^sd"):
    m = algs == alg
    err = 100 * (scale[m] - 1)
    ax[0].semilogy(err, np.array(cols["max_path_error"])[m], marker + "-", ms=3,
                   label=labels[alg])
    arrival = np.array([np.nan if v is None else v for v in cols["reference_arrival_time"]])
    ax[1].plot(err, arrival[m], marker + "-", ms=3, label=labels[alg])
m = algs == "alg2"
ax[1].plot(100 * (scale[m] - 1), np.array(cols["plant_min_time"])[m], "k--",
           label="true plant's minimum time")
ax[1].axhline(cols["plan_traversal_time"][0], color="0.5", lw=0.8, label="nominal plan")
ax[0].set(xlabel="mass error [%]", ylabel=f"max path error [{unit}]")
ax[1].set(xlabel="mass error [%]", ylabel="reference arrival time [s]")
for a in ax:
    a.grid(alpha=0.3)
    a.legend(fontsize=8)

# %% [markdown]
# What the figures show, checked against the table and a closed form:
#
# * every case ran (one row each, no error), and each plant's own minimum time is the
#   nominal plan's time times `sqrt(scale)` to 5e-4 (a mass `lambda m` along the same path
#   takes `sqrt(lambda)` as long without friction; the viscous term moves it by 1e-4);
# * on a heavier plant Algorithm 2 stays at least 4 times closer to the path than
#   nominal execution (22 times at +2 %, 4.8 at +50 %) and Algorithm 3 at least 10 times
#   closer than Algorithm 2;
# * on a lighter plant Algorithm 2 keeps the nominal plan's time (to 1e-3: it never
#   speeds up beyond the profile);
# * up to +30 % Algorithm 2's reference arrives within 6 % after the heavier plant's own
#   minimum time, Algorithm 3's within 1 % everywhere.  Past +30 % Algorithm 2's
#   reference arrives up to 1.6 % *before* the plant's minimum time: it outruns what the
#   robot can follow, and the robot leaves the path (0.12 V at +50 %).
#
# `--resume` finishes a sweep that was stopped; `--scheduler ADDRESS` runs the same spec
# on a Dask cluster.

# %%
def column(name, alg):
    return np.array([np.nan if v is None else v for v in cols[name]])[algs == alg]


assert table.num_rows == len(spec.cases) == 144 and all(e is None for e in cols["error"])
lam, plan_time = column("inertia_scale", "alg2"), cols["plan_traversal_time"][0]
np.testing.assert_allclose(column("plant_min_time", "alg2"), np.sqrt(lam) * plan_time,
                           rtol=5e-4)
heavy, light = lam > 1 + 1e-9, lam < 1 - 1e-9
error = {alg: column("max_path_error", alg) for alg in labels}
assert np.all(4 * error["alg2"][heavy] <= error["nominal"][heavy])
assert np.all(10 * error["alg3"][heavy] <= error["alg2"][heavy])
arrival = {alg: column("reference_arrival_time", alg) for alg in ("alg2", "alg3")}
np.testing.assert_allclose(arrival["alg2"][light], plan_time, rtol=1e-3)
ratio2 = arrival["alg2"] / column("plant_min_time", "alg2")
ratio3 = arrival["alg3"] / column("plant_min_time", "alg3")
upto30 = heavy & (lam <= 1.3 + 1e-9)
assert np.all((ratio2[upto30] >= 1) & (ratio2[upto30] <= 1.06)), ratio2[upto30]
assert np.all((ratio3 >= 1) & (ratio3 <= 1.01)), ratio3
