# %% [markdown]
# # 3. Robustness: nominal execution vs Algorithms 1 and 2 under mass errors
#
# The minimum-time plan uses all the torque, so any model error makes it
# unfollowable.  The sweep spec `models/sweeps/paper-mass.toml` runs the paper's
# case (lab2 along the ellipse, the paper-fig5 loop: `beta = 1, alpha = 20, k = 4,
# a = 0.05`) with the true masses from -20 % to +50 % of the model, for nominal
# execution and Algorithms 1 and 2: 108 closed-loop runs on a local Dask cluster,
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
from timescale.sweeps.report import SUMMARY_HEAD, format_table, summary_rows
from timescale.sweeps.spec import load_sweep_spec

spec = load_sweep_spec("paper-mass")
out = Path(tempfile.mkdtemp()) / "paper-mass"
outcome = run_sweep(spec, out, workers=2, progress=False)
print(f"{outcome.ran} cases on {outcome.workers} workers in {outcome.wall_time:.1f} s")
print(format_table(SUMMARY_HEAD, summary_rows(pq.read_table(out / "results"), "alg2")))

# %% [markdown]
# One row per case: its inputs, its metrics, how it ended, its wall time and the
# library versions.  Read with pyarrow (or pandas, polars, DuckDB).

# %%
table = pq.read_table(out / "results").sort_by("case_index")
cols = table.to_pydict()
print(table.num_rows, "rows;", ", ".join(table.column_names[:12]), "...")

# %%
labels = {"nominal": "nominal", "alg1": "Algorithm 1", "alg2": "Algorithm 2"}
fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
scale = np.array(cols["inertia_scale"])
algs = np.array(cols["algorithm"])
for alg, marker in zip(labels, "o^s"):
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
ax[0].set(xlabel="mass error [%]", ylabel="max path error [rad]")
ax[1].set(xlabel="mass error [%]", ylabel="reference arrival time [s]")
for a in ax:
    a.grid(alpha=0.3)
    a.legend(fontsize=8)

# %% [markdown]
# Algorithm 2 keeps the path error one to two orders of magnitude below nominal
# execution for every mass error, and its reference arrives a few per cent after the
# heavier plant's own minimum time; for a lighter plant it keeps the nominal
# plan's time (it never speeds up beyond the profile).  `--resume` finishes a sweep
# that was stopped; `--scheduler ADDRESS` runs the same spec on a Dask cluster.
