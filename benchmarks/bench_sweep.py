"""A robustness sweep as a user runs it: ``timescale sweep`` vs a serial loop of ``simulate()``.

Run:  python benchmarks/bench_sweep.py [--cases 1000] [--serial 12] [--warm]

The paper's case (lab2 along the ellipse, the paper-fig5 loop), the true masses drawn
uniformly in -20..+50 % of the model, the algorithm drawn from nominal / Algorithm 1 /
Algorithm 2 (seeded).  Each measurement is one fresh process, timed from outside:

* ``timescale sweep`` with 1 and with 2 local workers: the cluster's start, every
  import, plan and compile (or load) on the way included, every case also planning its
  plant's own minimum time, the results written to Parquet;
* the serial baseline: a fresh Python process that writes a scenario file per case and
  calls ``simulate()`` on it, the way a study was written before sweeps (each new plant
  builds its own closed loop); ``--serial`` cases of the same draws, the time per case
  multiplied out to ``--cases``.

By default every process starts from an empty compile cache (``TIMESCALE_CACHE_DIR``
in a temporary folder: a new machine); ``--warm`` keeps the user's cache.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path as FilePath

SPEC = """name = "bench-paper-mass"
scenario = "paper-fig5"
batch = 25
[sample]
mode = "random"
count = {cases}
seed = 0
[axes]
inertia_scale = {{ from = 0.8, to = 1.5 }}
algorithm = ["nominal", "alg1", "alg2"]
"""

SERIAL = r"""
import sys, pathlib
from timescale.simulation.scenario import load_scenario
from timescale.simulation.run import simulate
from timescale.sweeps.spec import load_sweep_spec
spec = load_sweep_spec(sys.argv[1])
base = pathlib.Path(load_scenario("paper-fig5").source).read_text()
work = pathlib.Path(sys.argv[2])
for i, case in enumerate(spec.cases[:int(sys.argv[3])]):
    text = base.replace("inertia_scale = 1.05", f"inertia_scale = {case['inertia_scale']!r}")
    file = work / f"case{i}.toml"
    file.write_text(text.replace('name = "paper-fig5"', f'name = "case{i}"'))
    simulate(file, case["algorithm"])
"""


def _timed(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--serial", type=int, default=12,
                        help="cases of the serial baseline (multiplied out)")
    parser.add_argument("--warm", action="store_true", help="keep the compile cache")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = FilePath(tmp)
        spec = work / "spec.toml"
        spec.write_text(SPEC.format(cases=args.cases))
        rows = []
        for workers in (1, 2):
            env = dict(os.environ)
            if not args.warm:
                env["TIMESCALE_CACHE_DIR"] = str(work / f"cache{workers}")
            wall = _timed([sys.executable, "-m", "timescale", "sweep", str(spec), "--out",
                           str(work / f"out{workers}"), "--workers", str(workers),
                           "--no-plots"], env)
            rows.append((f"timescale sweep, {workers} worker{'s' * (workers > 1)}",
                         args.cases, wall, wall))
        env = dict(os.environ)
        if not args.warm:
            env["TIMESCALE_CACHE_DIR"] = str(work / "cache_serial")
        wall = _timed([sys.executable, "-c", SERIAL, str(spec), str(work), str(args.serial)],
                      env)
        rows.append(("serial simulate() loop", args.serial, wall,
                     wall / args.serial * args.cases))
    one, two, serial = rows[0][3], rows[1][3], rows[2][3]
    print(f"{args.cases} cases of the paper case (lab2, mass -20..+50 %, 3 algorithms), "
          f"{'warm' if args.warm else 'empty'} compile cache, {os.cpu_count()} cores\n")
    print("| run | cases timed | wall (s) | wall for all cases (s) | cases/s | vs serial |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, n, wall, total in rows:
        print(f"| {name} | {n} | {wall:.1f} | {total:.1f} | {args.cases / total:.1f} | "
              f"{serial / total:.1f}x |")
    print(f"\n1 -> 2 workers: {one / two:.2f}x")


if __name__ == "__main__":
    main()
