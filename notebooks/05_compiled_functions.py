# %% [markdown]
# # 5. Compiled functions: generated C vs CasADi's virtual machine vs Pinocchio
#
# The same numbers three ways: `a1..a4(s)` of the panda along a spline on N
# grid points, (i) Pinocchio's `rnea` called from Python three times per point,
# (ii) our CasADi expressions in the virtual machine (`Function.map`), (iii) the
# generated C, batched in one call.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

from timescale import load_path, load_robot, project

robot, path = load_robot("panda"), load_path("panda-demo")
fast, vm = project(robot, path), project(robot, path, compiled=False)
model = robot.pinocchio_model
data = model.createData()


def pinocchio_coefficients(s):
    """a1..a4 (each (N, n)) by Pinocchio's rnea, three calls per point."""
    f, fd, fdd = path(s)
    zero = np.zeros(robot.n)
    a1, a2, a4 = np.empty_like(f), np.empty_like(f), np.empty_like(f)
    for k in range(s.size):
        a4[k] = pin.rnea(model, data, f[k], zero, zero)
        a1[k] = pin.rnea(model, data, f[k], zero, fd[k]) - a4[k]
        a2[k] = pin.rnea(model, data, f[k], fd[k], fdd[k]) - a4[k]
    return a1, a2, robot.damping * fd, a4


def timed(fn, *args, repeat=5):
    """The fastest of ``repeat`` calls (s; a busy machine only adds), and the output."""
    fn(*args)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t)
    return best, out


sizes = [10, 100, 1000, 4000]
results = {"Pinocchio from Python": [], "CasADi VM": [], "generated C": []}
for N in sizes:
    s = np.linspace(0, 1, N)
    t_pin, a_pin = timed(pinocchio_coefficients, s)
    t_vm, _ = timed(vm.sample, s)
    t_c, a_c = timed(fast.sample, s)
    for a, mine in zip(a_pin, (a_c.a1, a_c.a2, a_c.a3, a_c.a4)):  # the same numbers
        assert np.abs(a - mine).max() <= 1e-9 * max(1.0, np.abs(a).max())
    for key, t in zip(results, (t_pin, t_vm, t_c)):
        results[key].append(t)
    print(f"N={N}: Pinocchio {t_pin * 1e3:.2f} ms, VM {t_vm * 1e3:.2f} ms, C {t_c * 1e3:.3f} ms "
          f"({t_pin / t_c:.0f}x)")

# %%
fig, ax = plt.subplots(figsize=(6, 4))
for key, times in results.items():
    ax.loglog(sizes, np.array(times) * 1e3, "o-", label=key)
ax.set_xlabel("grid points N")
ax.set_ylabel("a1..a4 on N points [ms]")
ax.legend()

# %% [markdown]
# At 4000 points one batched call of the generated C beats both a Python loop over
# Pinocchio and CasADi's virtual machine; the margin asserted, 3x, is a sixth of the one
# measured (each time the fastest of five calls: about 20x and 30x), so a busy machine
# does not fail it.

# %%
c, vm_time, pin_time = (results[k][-1] for k in ("generated C", "CasADi VM",
                                                  "Pinocchio from Python"))
assert 3 * c < pin_time and 3 * c < vm_time, (c, vm_time, pin_time)
