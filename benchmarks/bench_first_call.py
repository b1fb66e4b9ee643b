"""plan() as a user meets it: the first call in a fresh process, with an empty compile cache
and with a warm one, and later calls in the same process.

Run:  python benchmarks/bench_first_call.py [--repeat R] [--against CHECKOUT]

``--against``: another source tree of timescale (e.g. a worktree of main), measured in
the same run, interleaved case by case (its package first on ``PYTHONPATH``), with the
ratio theirs / ours.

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


def _env(cache: str, tree: str | None) -> dict:
    env = dict(os.environ, TIMESCALE_CACHE_DIR=cache, TIMESCALE_COMPILE_NOTICE="0")
    if tree:
        env["PYTHONPATH"] = tree
    return env


def fresh(case: str, cache: str, tree: str | None = None) -> float:
    """Seconds of import + the case's setup + plan() in a new process using ``cache``."""
    code = (PRELUDE.format(here=str(HERE)) + CASES[case].replace("SEED", "987") + "\n"
            "plan(robot, path, limits)\nprint(time.perf_counter() - t0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_env(cache, tree), check=True, cwd=tempfile.gettempdir())
    return float(out.stdout.strip().splitlines()[-1])


def warm(case: str, repeat: int, cache: str, tree: str | None = None) -> float:
    """Median seconds of plan() over ``repeat`` calls after a first one, in a process."""
    code = (PRELUDE.format(here=str(HERE)) + "times = []\n"
            f"for seed in range({repeat + 1}):\n"
            "    " + CASES[case].replace("SEED", "seed") + "\n"
            "    t = time.perf_counter(); plan(robot, path, limits)\n"
            "    times.append(time.perf_counter() - t)\n"
            "print(sorted(times[1:])[len(times[1:]) // 2])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_env(cache, tree), check=True, cwd=tempfile.gettempdir())
    return float(out.stdout.strip().splitlines()[-1])


def _row(case: str, repeat: int, tree: str | None) -> tuple[float, float, float]:
    with tempfile.TemporaryDirectory(prefix="ts-bench-cache-") as cache:
        return fresh(case, cache, tree), fresh(case, cache, tree), warm(case, repeat, cache,
                                                                         tree)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--against", default=None)
    args = parser.parse_args()
    heads = ["fresh process, empty cache", "fresh process, warm cache", "warm (median)"]
    if args.against:
        heads = [f"{h}: {w}" for h in heads for w in ("this", "against", "ratio")]
    print("| case | " + " | ".join(heads) + " |")
    print("|---|" + "---:|" * len(heads))
    for case in CASES:
        ours = _row(case, args.repeat, None)
        cells = [f"{ours[0]:.2f} s", f"{ours[1]:.2f} s", f"{ours[2] * 1e3:.1f} ms"]
        if args.against:
            theirs = _row(case, args.repeat, args.against)
            cells = [c for i in range(3) for c in (
                cells[i], f"{theirs[i]:.2f} s" if i < 2 else f"{theirs[i] * 1e3:.1f} ms",
                f"{theirs[i] / ours[i]:.2f}x")]
        print(f"| {case} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
