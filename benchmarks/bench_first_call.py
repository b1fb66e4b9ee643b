"""plan() as a user meets it: the first call in a fresh process, with an empty compile cache
and with a warm one, and later calls in the same process.

Run:  python benchmarks/bench_first_call.py [--repeat R]

Cases: the built-in ``ur5-demo`` and ``panda-demo`` paths (default limits, the robots as
``load_robot`` gives them) and new random 5-waypoint ur5 paths (bench_planner's
``random_path``, with its joint-acceleration limits).  Columns:

* fresh process, empty cache: ``python -c`` with ``TIMESCALE_CACHE_DIR`` a new folder:
  import, code generation and compilation of everything the call needs, plan();
* fresh process, warm cache: the same again with that folder kept (the libraries load);
* warm: median over R calls of plan() in one process after a first call (a new random
  path each call for the random case; the same demo path again for the demos).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

CASES = {
    "ur5-demo": "robot = load_robot('ur5'); path = load_path('ur5-demo'); limits = Limits()",
    "panda-demo": ("robot = load_robot('panda'); path = load_path('panda-demo'); "
                   "limits = Limits()"),
    "ur5 random 5": ("robot = load_robot('ur5', damping=0.0); "
                     "path = random_path(robot, 5, np.random.default_rng(SEED)); "
                     "limits = Limits(acceleration=ROBOTS['ur5'])"),
}

PRELUDE = (
    "import time; t0 = time.perf_counter()\n"
    "import sys; sys.path.insert(0, {here!r})\n"
    "import numpy as np\n"
    "from timescale import load_path, load_robot\n"
    "from timescale.planning.constraints import Limits\n"
    "from timescale.planning.planner import plan\n"
    "from bench_planner import ROBOTS, random_path\n")


def fresh(case: str, cache: str) -> float:
    """Seconds of import + the case's setup + plan() in a new process using ``cache``."""
    code = (PRELUDE.format(here=str(HERE)) + CASES[case].replace("SEED", "987") + "\n"
            "plan(robot, path, limits)\nprint(time.perf_counter() - t0)\n")
    env = dict(os.environ, TIMESCALE_CACHE_DIR=cache, TIMESCALE_COMPILE_NOTICE="0")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def warm(case: str, repeat: int, cache: str) -> float:
    """Median seconds of plan() over ``repeat`` calls after a first one, in a process."""
    code = (PRELUDE.format(here=str(HERE)) + "times = []\n"
            f"for seed in range({repeat + 1}):\n"
            "    " + CASES[case].replace("SEED", "seed") + "\n"
            "    t = time.perf_counter(); plan(robot, path, limits)\n"
            "    times.append(time.perf_counter() - t)\n"
            "print(sorted(times[1:])[len(times[1:]) // 2])\n")
    env = dict(os.environ, TIMESCALE_CACHE_DIR=cache, TIMESCALE_COMPILE_NOTICE="0")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    print("| case | fresh process, empty cache | fresh process, warm cache | warm (median) |")
    print("|---|---:|---:|---:|")
    for case in CASES:
        with tempfile.TemporaryDirectory(prefix="ts-bench-cache-") as cache:
            cold = fresh(case, cache)
            hot = fresh(case, cache)
            w = warm(case, args.repeat, cache)
        print(f"| {case} | {cold:.2f} s | {hot:.2f} s | {w * 1e3:.1f} ms |", flush=True)


if __name__ == "__main__":
    main()
