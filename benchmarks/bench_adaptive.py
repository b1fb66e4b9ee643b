"""Algorithm 3 against Algorithm 2: the issue's target cases, the cost of a run, and the
example sweeps case by case.

Run:  python benchmarks/bench_adaptive.py [--sweeps]

1. Targets: the paper's case (lab2, masses +5 %, paper gains), lab2 with 1.5x masses, and
   the UR5 with an unmodelled 5 kg and 8 kg payload (README gains); each run with
   Algorithm 2 and with Algorithm 3 (the scenario's [adaptation], or the defaults), in
   continuous time, generated C.  "robot at end" is the first time the reference is at
   sf and the robot within 1e-3 rad of f(sf); "/ min" divides it by the plant's own
   minimum time on the path (plan() of the true robot at the planner's limits).
2. Cost: wall time per simulated second of each run (the first run of each case
   compiles nothing: the compiled steps are loaded first), and Algorithm 3's share in
   estimation and re-planning; the re-plan's median wall time.
3. The re-planner exported as C (``export-c --algorithm alg3``: ``ts_replan_profile``,
   compiled with gcc -O2) against the Python re-planner the simulator runs
   (``Replanner.profile``), the same re-plan: the whole path from rest, with the plant's
   model (lab2 x1.5 masses; ur5 + 5 kg); medians of 30 calls each.
4. ``--sweeps``: ``paper-mass`` and ``ur5-payload`` (models/sweeps) on 2 workers; per
   plant, Algorithm 3 against Algorithm 2 on the same plant.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from timescale.export.plan_file import adaptive_export, config_from_file
from timescale.export.step import export_c
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.planning.planner import plan
from timescale.planning.replanner import Replanner
from timescale.simulation.adaptive import Adaptation, run_adaptive
from timescale.simulation.loop_config import model_parameters
from timescale.simulation.run import run_config
from timescale.simulation.scenario import adaptation_of, build, limits_of, load_scenario

CASES = [
    ("paper (lab2, +5 % mass)", "paper-fig5", lambda m: m.with_scaled_inertia(1.05)),
    ("lab2, x1.5 mass", "paper-fig5", lambda m: m.with_scaled_inertia(1.5)),
    ("ur5 + 5 kg", "ur5-payload", lambda m: m.with_payload(5.0, [0.0, 0.05, 0.0])),
    ("ur5 + 8 kg", "ur5-payload", lambda m: m.with_payload(8.0, [0.0, 0.05, 0.0])),
]


def _arrival(cfg, rec, tol: float = 1e-3) -> float | None:
    gap = np.abs(rec.q - cfg.path(cfg.path.sf)[0]).max(axis=1)
    ok = (rec.s >= cfg.path.sf) & (gap <= tol)
    return float(rec.t[np.argmax(ok)]) if ok.any() else None


def targets() -> None:
    print("| case | algorithm | robot at end (s) | / plant min. time | max path error (rad) | "
          "wall per simulated s | re-plans | re-plan wall, median |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for label, name, plant_of in CASES:
        scenario = load_scenario(name)
        cfg, nominal = build(scenario, "alg2")
        cfg = dataclasses.replace(cfg, plant=plant_of(cfg.model))
        adaptation = adaptation_of(scenario, "alg3") or Adaptation()
        own = plan(cfg.plant, cfg.path, limits_of(scenario.spec)).traversal_time
        duration = 3 * own
        run_config(cfg, 0.05)  # load the compiled steps before timing
        run_adaptive(cfg, nominal.constraints, nominal.grid, adaptation, 0.05)
        for alg in ("alg2", "alg3"):
            t0 = time.perf_counter()
            if alg == "alg2":
                rec, m = run_config(cfg, duration)
                replans = "-"
                replan_wall = "-"
            else:
                rec, m, log = run_adaptive(cfg, nominal.constraints, nominal.grid,
                                           adaptation, duration)
                replans = str(len(log.replans))
                walls = [r["wall"] for r in log.replans]
                replan_wall = f"{np.median(walls) * 1e3:.1f} ms" if walls else "-"
            wall = time.perf_counter() - t0
            t_end = _arrival(cfg, rec)
            simulated = float(rec.t[-1])
            print(f"| {label} | {alg} | {'-' if t_end is None else f'{t_end:.4f}'} | "
                  f"{'-' if t_end is None else f'{t_end / own:.4f}'} | "
                  f"{m['max_path_error']:.3g} | {wall / simulated:.3f} s | {replans} | "
                  f"{replan_wall} |")


def sweeps() -> None:
    import pyarrow.parquet as pq

    from timescale.sweeps.campaign import run_sweep
    from timescale.sweeps.spec import load_sweep_spec

    print("\n| sweep | plants | alg3 reaches the end | alg3 more path error than alg2 | "
          "alg3 path error max (rad) | alg2 path error max (rad) | "
          "alg3 robot at end / plant min., max | wall |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in ("paper-mass", "ur5-payload"):
        spec = load_sweep_spec(name)
        out = Path(tempfile.mkdtemp()) / name
        t0 = time.perf_counter()
        run_sweep(spec, out, workers=2, progress=False)
        wall = time.perf_counter() - t0
        rows = pq.read_table(out / "results").to_pylist()
        axes = [a for a in spec.axes if a != "algorithm"]
        runs: dict = {}
        for r in rows:
            runs.setdefault(tuple(str(r[a]) for a in axes), {})[r["algorithm"]] = r
        a3 = [v["alg3"] for v in runs.values()]
        worse = sum(v["alg3"]["max_path_error"] > v["alg2"]["max_path_error"]
                    for v in runs.values())
        ratios = [r["time_ratio"] for r in a3 if r["time_ratio"] is not None]
        print(f"| {name} | {len(runs)} | {sum(bool(r['reached_end']) for r in a3)} | {worse} | "
              f"{max(r['max_path_error'] for r in a3):.3g} | "
              f"{max(v['alg2']['max_path_error'] for v in runs.values()):.3g} | "
              f"{max(ratios):.4f} | {wall:.0f} s |")


_TIMER_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "timescale_online.h"
static int cmp(const void *a, const void *b) {
  double d = *(const double *)a - *(const double *)b; return (d > 0) - (d < 0); }
int main(void) {
  static double model[TS_MODEL_PARAMETERS], s[TS_PROFILE_CAPACITY + 1],
      xa[TS_PROFILE_CAPACITY], xb[TS_PROFILE_CAPACITY], da[TS_PROFILE_CAPACITY],
      db[TS_PROFILE_CAPACITY], t[30];
  ts_state st; int i, cells = 0; struct timespec a, b;
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i) if (scanf("%lf", &model[i]) != 1) return 1;
  if (ts_set_model(model)) return 2;
  ts_init(&st);
  for (i = 0; i < 30; ++i) {
    clock_gettime(CLOCK_MONOTONIC, &a);
    if (ts_replan_profile(&st, &cells, s, xa, xb, da, db)) return 3;
    clock_gettime(CLOCK_MONOTONIC, &b);
    t[i] = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
  }
  qsort(t, 30, sizeof t[0], cmp);
  printf("%d %.9g\n", cells, t[15]);
  return 0;
}
"""

#: (label, scenario, plant, gains) of the exported re-planner's rows
REPLAN_CASES = [("lab2, x1.5 mass", "paper-fig5", lambda m: m.with_scaled_inertia(1.5),
                 (81.0, 18.0)),
                ("ur5 + 5 kg", "ur5-payload", lambda m: m.with_payload(5.0, [0.0, 0.05, 0.0]),
                 (2500.0, 100.0))]


def exported_replanner() -> None:
    if shutil.which("gcc") is None:
        print("\n(no gcc: the exported re-planner is not timed)")
        return
    print("\n| robot | re-plan from rest: cells | Python re-planner (simulator) | "
          "exported C (ts_replan_profile) | ratio |")
    print("|---|---:|---:|---:|---:|")
    for label, name, plant_of, (kp, kv) in REPLAN_CASES:
        scenario = load_scenario(name)
        _, nominal = build(scenario, "alg2")
        plant = plant_of(nominal.trajectory.dynamics.robot)
        model = model_parameters(plant)
        m = plant.tree.LINK_PARAMETERS * plant.n
        with tempfile.TemporaryDirectory() as tmp:
            file = Path(tmp) / "plan.npz"
            nominal.trajectory.save(file)
            robot = nominal.trajectory.dynamics.robot
            cfg = config_from_file(file, "computed-torque", Gains.of([kp], [kv], robot.n),
                                   SecondaryLoop("alg2"), 0.001)
            adaptation = adaptation_of(scenario, "alg3") or Adaptation()
            cfg, est, replan = adaptive_export(file, cfg, adaptation)
            written = export_c(cfg, Path(tmp) / "out", est, replan)
            (Path(tmp) / "timer.c").write_text(_TIMER_C)
            subprocess.run(["gcc", "-std=c99", "-O2", "-I", str(Path(tmp) / "out"), "-o",
                            str(Path(tmp) / "timer"), str(Path(tmp) / "timer.c"),
                            written["source"], "-lm"], check=True, capture_output=True)
            out = subprocess.run([str(Path(tmp) / "timer")], capture_output=True, text=True,
                                 check=True,
                                 input=" ".join(repr(float(v)) for v in model) + "\n")
            cells, c_time = out.stdout.split()
            replanner = Replanner(*replan)
            walls = []
            for _ in range(30):
                t0 = time.perf_counter()
                replanner.profile(model[:m], model[m:], cfg.path.s0, 0.0)
                walls.append(time.perf_counter() - t0)
        py = float(np.median(walls))
        print(f"| {label} | {cells} | {py * 1e3:.2f} ms | {float(c_time) * 1e3:.2f} ms | "
              f"{py / float(c_time):.1f}x |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sweeps", action="store_true", help="also run both example sweeps")
    args = ap.parse_args()
    targets()
    exported_replanner()
    if args.sweeps:
        sweeps()


if __name__ == "__main__":
    main()
