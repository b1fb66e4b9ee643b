"""On-line scaling and the closed loop: generated C vs Python, same machine, same run.

Run:  python benchmarks/bench_online.py

Per robot (lab2 on paper-ellipse, ur5 and panda on their demo splines, each with
a 5 % inertia error and computed torque):

* one Algorithm 2 step (controller b1, b2 + bounds eqs. 10-13 + saturation +
  gamma filter): generated C called from C (the library's batch loop over 10^5
  states, time per state) and called from Python (one ``casadi.external`` call);
* the closed loop for 5 s at 1 kHz (RK4, controller at every stage): (i) the loop
  as a user writes it by hand - plain Python, Pinocchio's rnea for b1, b2 and aba for
  the plant, the path and profile tabulated and interpolated, the secondary loop in
  Python - (i') the same loop calling timescale's path and profile objects per point,
  and (ii) our generated-C rollout (one call); steps per second, real-time factor
  (simulated / wall time), and the ratio to (i); and (iii) the same
  rollout in sampled mode, a 1 kHz digital controller (torque held over the
  millisecond, the plant integrated by one RK4 step); and (iv) Algorithm 3 on the same
  plant (the C loop with its model as data; the estimator and a re-plan every 50 ms in
  Python between its calls), over the run until the robot is at the end.
"""

from __future__ import annotations

import dataclasses
import subprocess
import tempfile
import time
from pathlib import Path as FilePath

import casadi as ca
import numpy as np
import pinocchio as pin

from timescale import load_path, load_robot
from timescale.codegen.compile import compile_functions
from timescale.codegen.native import native_batch
from timescale.export.step import export_c
from timescale.online.controllers import Gains, controller_terms
from timescale.online.reference_profile import ReferenceProfile
from timescale.online.scaling import SecondaryLoop, bounds_reference, bounds_sx
from timescale.planning.planner import plan
from timescale.simulation.adaptive import Adaptation, run_adaptive
from timescale.simulation.closed_loop import compiled_step, rollout
from timescale.simulation.loop_config import LoopConfig, initial_state

CASES = [("lab2", "paper-ellipse", 81.0, 18.0), ("ur5", "ur5-demo", 2500.0, 100.0),
         ("panda", "panda-demo", 2500.0, 100.0)]
SECONDS, DT = 5.0, 1e-3


def scaler_function(cfg: LoopConfig) -> ca.Function:
    """One Algorithm 2 step: (q, v, s, sd, xf) -> (tau_cmd, sdd, xf_dot)."""
    n = cfg.n
    q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
    s, sd, xf = ca.SX.sym("s"), ca.SX.sym("sd"), ca.SX.sym("xf")
    f, fd, fdd = cfg.path.symbolic(s)
    b1, b2 = controller_terms(cfg.controller, cfg.model, ca.DM(cfg.gains.kp),
                              ca.DM(cfg.gains.kv), f, fd, fdd, sd, q, v)
    tmax = ca.DM(cfg.model.torque_limits)
    smin, smax = bounds_sx(b1, b2, -tmax, tmax, ca.DM(cfg.eps))
    sdn, sddn = cfg.profile.function(s)
    sdd, xf_dot, _, _ = cfg.loop.sx(sd, xf, sdn, sddn, smin, smax)  # constants inlined
    return ca.Function(f"alg2_step_{cfg.model.name}", [q, v, s, sd, xf],
                       [b1 * sdd + b2, sdd, xf_dot])


#: points of the tables the hand-written loop interpolates the path and the profile on
USER_TABLE_POINTS = 100_001


def _closed_loop(cfg: LoopConfig, steps: int, reference, conf_m, conf_p) -> float:
    """The closed loop in plain Python + Pinocchio (rnea for b1, b2, aba for the plant, the
    bounds and Algorithm 2 eq. by eq., RK4): ``reference(s) -> f, f', f'', s'_n, s''_n``
    and ``conf_m, conf_p`` (q -> Pinocchio's configuration) are what the two variants
    differ in.  Returns the wall time (s)."""
    model_m, model_p = cfg.model.pinocchio_model, cfg.plant.pinocchio_model
    dm, dp = model_m.createData(), model_p.createData()
    n, h = cfg.n, cfg.dt
    Dm, Dp = cfg.model.damping, cfg.plant.damping
    kp, kv = cfg.gains.kp, cfg.gains.kv
    tmax, tlim = cfg.model.torque_limits, cfg.plant.torque_limits
    eps, loop = cfg.eps, cfg.loop
    zero = np.zeros(n)

    def rhs(q, v, s, sd, xf):
        f, fd, fdd, sdn, sddn = reference(s)
        qm = conf_m(q)
        g = pin.rnea(model_m, dm, qm, zero, zero)
        b1 = pin.rnea(model_m, dm, qm, zero, fd) - g
        e, ed = f - q, fd * sd - v
        b2 = pin.rnea(model_m, dm, qm, v, fdd * sd**2 + kp * e + kv * ed) + Dm * v
        smin, smax = bounds_reference(b1, b2, -tmax, tmax, eps)
        sdd, xf_dot, _, _ = loop.reference(sd, xf, float(sdn), float(sddn), smin, smax)
        tau = np.clip(b1 * sdd + b2, -tlim, tlim)
        a = pin.aba(model_p, dp, conf_p(q), v, tau - Dp * v)
        return [v, a, sd, sdd, xf_dot]

    z = [initial_state(cfg)[:n], np.zeros(n), cfg.path.s0, 0.0, 0.0]
    t0 = time.perf_counter()
    for _ in range(steps):
        k1 = rhs(*z)
        k2 = rhs(*[a + 0.5 * h * b for a, b in zip(z, k1)])
        k3 = rhs(*[a + 0.5 * h * b for a, b in zip(z, k2)])
        k4 = rhs(*[a + h * b for a, b in zip(z, k3)])
        z = [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in
             zip(z, k1, k2, k3, k4)]
        z[3] = max(z[3], 0.0)
    return time.perf_counter() - t0


def user_loop(cfg: LoopConfig, steps: int) -> float:
    """The closed loop as a user writes it by hand: plain Python, Pinocchio's ``rnea`` and
    ``aba`` called directly, the path ``f, f', f''`` and the profile ``s'_n, s''_n``
    tabulated once and interpolated linearly (``bisect``) - no CasADi in the loop; the
    same RK4, bounds and Algorithm 2.  Returns the wall time (s)."""
    from bisect import bisect_right

    path, n = cfg.path, cfg.n
    grid = path.grid(USER_TABLE_POINTS)
    F, FD, FDD = path(grid)
    SD, SDD = (np.asarray(v, float) for v in cfg.profile.at(grid))
    knots = grid.tolist()
    s0, sf, last = path.s0, path.sf, USER_TABLE_POINTS - 2

    def reference(s):
        sc = min(max(s, s0), sf)
        k = min(bisect_right(knots, sc) - 1, last)
        w = (sc - knots[k]) / (knots[k + 1] - knots[k])
        return tuple(T[k] + w * (T[k + 1] - T[k]) for T in (F, FD, FDD, SD, SDD))

    def same(q):
        return q
    # (revolute joints only: Pinocchio's configuration is q itself)
    conf_m = same if cfg.model.pinocchio_model.nq == n else cfg.model.to_pinocchio_configuration
    conf_p = same if cfg.plant.pinocchio_model.nq == n else cfg.plant.to_pinocchio_configuration
    return _closed_loop(cfg, steps, reference, conf_m, conf_p)


def python_loop(cfg: LoopConfig, steps: int) -> float:
    """The closed loop in plain Python + Pinocchio, the path and the profile evaluated
    through timescale's own objects per call (CasADi / numpy on one point); returns the
    wall time (s)."""
    path, prof = cfg.path, cfg.profile

    def reference(s):
        f, fd, fdd = path(min(max(s, path.s0), path.sf))
        sdn, sddn = prof.at(s)
        return f, fd, fdd, sdn, sddn
    return _closed_loop(cfg, steps, reference, cfg.model.to_pinocchio_configuration,
                        cfg.plant.to_pinocchio_configuration)


_TIMING_MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "timescale_online.h"
int main(void) {
  ts_state st; ts_output out; double q[TS_N], qd[TS_N]; int i, k, reps = 200000;
  struct timespec a, b;
  for (i = 0; i < TS_N; ++i) { scanf("%lf", &q[i]); qd[i] = 0.0; }
  ts_init(&st);
  clock_gettime(CLOCK_MONOTONIC, &a);
  for (k = 0; k < reps; ++k) {
    if (st.s >= TS_SF) ts_init(&st);            /* keep it on the path */
    ts_step(&st, q, qd, 1e-3, &out);
  }
  clock_gettime(CLOCK_MONOTONIC, &b);
  printf("%.6g\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / reps);
  return 0;
}
"""


def exported_step_ns(cfg: LoopConfig) -> float:
    """``ts_step`` of ``timescale export-c`` for ``cfg``, compiled with gcc -O2 and timed
    in C (ns per step, the measurement held at the path's start)."""
    with tempfile.TemporaryDirectory() as tmp:
        sampled = dataclasses.replace(cfg, mode="sampled", substeps=1, name="bench_export")
        written = export_c(sampled, tmp)
        (FilePath(tmp) / "main.c").write_text(_TIMING_MAIN)
        exe = FilePath(tmp) / "timing"
        subprocess.run(["gcc", "-std=c99", "-O2", "-I", tmp, "-o", str(exe),
                        str(FilePath(tmp) / "main.c"), written["source"], "-lm"], check=True,
                       capture_output=True)
        q0 = " ".join(repr(float(v)) for v in cfg.path(cfg.path.s0)[0])
        out = subprocess.run([str(exe)], input=q0, capture_output=True, text=True, check=True)
        return float(out.stdout)


def main() -> None:
    steps = int(SECONDS / DT)
    rows_step, rows_loop = [], []
    for name, path_name, kp, kv in CASES:
        robot, path = load_robot(name), load_path(path_name)
        p = plan(robot, path)
        cfg = LoopConfig(robot, robot.with_scaled_inertia(1.05), path,
                         ReferenceProfile.from_trajectory(p.trajectory), "computed-torque",
                         Gains.of(kp, kv, robot.n), SecondaryLoop("alg2", 20, 1, 4, 0.05),
                         dt=DT, name=f"bench_{name}")
        fn = scaler_function(cfg)
        ext = compile_functions([fn], f"bench_alg2_{name}")[0]
        native = native_batch(ext)
        N = 100_000
        rng = np.random.default_rng(0)
        f0 = path(path.grid(N))[0]
        inputs = [np.ascontiguousarray(f0 + 0.01 * rng.normal(size=f0.shape)),
                  np.ascontiguousarray(0.1 * rng.normal(size=f0.shape)),
                  np.ascontiguousarray(path.grid(N)[:, None]),
                  np.ascontiguousarray(rng.uniform(0, 2, (N, 1))), np.zeros((N, 1))]
        native(inputs, N)
        t = time.perf_counter()
        native(inputs, N)
        from_c = (time.perf_counter() - t) / N
        args = [inputs[0][0], inputs[1][0], float(inputs[2][0, 0]), 1.0, 0.0]
        t = time.perf_counter()
        for _ in range(2000):
            ext(*args)
        from_py = (time.perf_counter() - t) / 2000
        rows_step.append((name, from_c, from_py, exported_step_ns(cfg) * 1e-9))
        step = compiled_step(cfg)
        rollout(cfg, 10, step=step)
        t = time.perf_counter()
        rollout(cfg, steps, step=step)
        c_time = time.perf_counter() - t
        sampled = dataclasses.replace(cfg, mode="sampled", substeps=1, name=f"bench_s_{name}")
        step_s = compiled_step(sampled)
        rollout(sampled, 10, step=step_s)
        t = time.perf_counter()
        rollout(sampled, steps, step=step_s)
        s_time = time.perf_counter() - t
        # Algorithm 3: the same C loop with the model as data, the estimator and a
        # re-plan every 50 ms between its calls (the run ends when the robot is at the end)
        run_adaptive(cfg, p.constraints, p.grid, Adaptation(), 0.1)
        t = time.perf_counter()
        rec3, _, _ = run_adaptive(cfg, p.constraints, p.grid, Adaptation(), SECONDS)
        a3 = (time.perf_counter() - t, rec3.t.size - 1)
        py_steps = steps if name == "lab2" else steps // 5
        py_time = python_loop(cfg, py_steps) * steps / py_steps
        user_time = user_loop(cfg, py_steps) * steps / py_steps
        rows_loop.append((name, user_time, py_time, c_time, s_time, a3))
    print("| robot | Algorithm 2 step, C from C | from Python | ratio | export-c ts_step "
          "(path + profile lookup, controller, bounds, Alg. 2) |")
    print("|---|---:|---:|---:|---:|")
    for name, c, py, exported in rows_step:
        print(f"| {name} | {c * 1e9:.0f} ns | {py * 1e6:.1f} µs | {py / c:.0f}× | "
              f"{exported * 1e9:.0f} ns |")
    print()
    print(f"| robot | closed loop {SECONDS:g} s at {1 / DT:g} Hz | steps/s | real-time factor "
          "| ratio |")
    print("|---|---|---:|---:|---:|")
    for name, user, py, c, sampled, (a3_wall, a3_steps) in rows_loop:
        for label, wall in (("Python + Pinocchio, by hand (tables, no CasADi)", user),
                            ("Python + Pinocchio, timescale's path/profile per call", py),
                            ("timescale generated C", c),
                            ("timescale generated C, sampled 1 kHz", sampled)):
            print(f"| {name} | {label} | {steps / wall:,.0f} | {SECONDS / wall:,.1f} | "
                  f"{user / wall:.1f}× |")
        rate = a3_steps / a3_wall
        print(f"| {name} | Algorithm 3: generated C loop; estimator (C) and re-plans "
              f"(every 50 ms) between its calls | {rate:,.0f} | {rate * DT:,.1f} | "
              f"{rate / (steps / user):.1f}× |")


if __name__ == "__main__":
    main()
