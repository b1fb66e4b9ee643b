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
3. ``--sweeps``: ``paper-mass`` and ``ur5-payload`` (models/sweeps) on 2 workers; per
   plant, Algorithm 3 against Algorithm 2 on the same plant.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from timescale.planning.planner import plan
from timescale.simulation.adaptive import Adaptation, run_adaptive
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sweeps", action="store_true", help="also run both example sweeps")
    args = ap.parse_args()
    targets()
    if args.sweeps:
        sweeps()


if __name__ == "__main__":
    main()
