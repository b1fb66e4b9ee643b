"""Inverse dynamics and path projection: Pinocchio from Python vs CasADi VM vs our compiled C.

Run:  python benchmarks/bench_dynamics.py [--repeat R]

For ur5 and panda it prints, per call and per 1000-point grid:
  (i)   pinocchio.rnea called from Python (for a1..a4: 3 calls per grid point, the
        way toppra users build the coefficients), the reference;
  (ii)  the CasADi virtual machine (our SX functions, batched with Function.map);
  (iii) our generated C, batched in one call;
with the speed-up of each over (i).  Median of R repeats, same process, same machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from timescale import load_path, load_robot, project
from timescale.codegen.batch import BatchFunction

GRID = 1000


def _median_time(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def bench(robot_name: str, path_name: str, repeat: int) -> list[tuple[str, str, float]]:
    robot, path = load_robot(robot_name), load_path(path_name)
    model = robot.pinocchio_model
    data = model.createData()
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (GRID, robot.n))
    v = rng.uniform(-1, 1, (GRID, robot.n))
    a = rng.uniform(-1, 1, (GRID, robot.n))
    qp = robot.to_pinocchio_configuration(q)
    rows = []

    def pin_id():
        for k in range(GRID):
            pin.rnea(model, data, qp[k], v[k], a[k])

    vm_id = BatchFunction(robot.functions["inverse_dynamics"])
    robot.inverse_dynamics(q, v, a)  # compile (cached) before timing
    rows.append(("inverse dynamics, per call", "pinocchio.rnea (Python loop)",
                 _median_time(pin_id, repeat) / GRID))
    rows.append(("inverse dynamics, per call", "CasADi VM (batched)",
                 _median_time(lambda: vm_id(q, v, a), repeat) / GRID))
    rows.append(("inverse dynamics, per call", "timescale C (batched)",
                 _median_time(lambda: robot.inverse_dynamics(q, v, a), repeat) / GRID))

    s = path.grid(GRID)
    proj = project(robot, path)
    proj_vm = project(robot, path, compiled=False)

    def pin_coefficients():
        f, fd, fdd = path(s)  # one batched call for the path itself
        fq = robot.to_pinocchio_configuration(f)
        zero = np.zeros(robot.n)
        out = np.empty((4, GRID, robot.n))
        for k in range(GRID):
            g = pin.rnea(model, data, fq[k], zero, zero)
            out[0, k] = pin.rnea(model, data, fq[k], zero, fd[k]) - g
            out[1, k] = pin.rnea(model, data, fq[k], fd[k], fdd[k]) - g
            out[3, k] = g
        out[2] = robot.damping * fd
        return out

    label = f"a1..a4 on {GRID} points"
    rows.append((label, "pinocchio.rnea x3 per point", _median_time(pin_coefficients, repeat)))
    rows.append((label, "CasADi VM (Function.map)",
                 _median_time(lambda: proj_vm.sample(s), repeat)))
    rows.append((label, "timescale C (batched)", _median_time(lambda: proj.sample(s), repeat)))
    # the two coefficient sets agree: a benchmark of wrong numbers is worthless
    ref, ours = pin_coefficients(), proj.sample(s)
    assert np.abs(ref[0] - ours.a1).max() < 1e-9 and np.abs(ref[1] - ours.a2).max() < 1e-9
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    print("| robot | quantity | implementation | time | speed-up vs (i) |")
    print("|---|---|---|---:|---:|")
    for robot_name, path_name in (("ur5", "ur5-demo"), ("panda", "panda-demo")):
        rows = bench(robot_name, path_name, args.repeat)
        ref = {}
        for quantity, impl, t in rows:
            ref.setdefault(quantity, t)
            unit = f"{t * 1e6:.2f} µs" if t < 1e-3 else f"{t * 1e3:.3f} ms"
            print(f"| {robot_name} | {quantity} | {impl} | {unit} | {ref[quantity] / t:.1f}× |")


if __name__ == "__main__":
    main()
