"""The phase-plane planner's compiled code: the maximum velocity curve at one point and the
RK4 / implicit sweep steps, as CasADi graphs over ``R`` constraint rows given as data, and
the hand-written C sweep that stands in for the steps (:func:`sweep_kernel`).

They depend on the number of rows alone (never on a robot or a path), and are compiled
once per ``R`` (:func:`~timescale.codegen.compile.compile_recipe`, keyed by this module's source
and the tolerances', so a library on disk loads without building its graphs).
:mod:`timescale.planning.phase_plane` drives them.
"""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import casadi as ca
import numpy as np

from .. import tolerances
from ..codegen.compile import compile_c, compile_recipe, source_hash
from ..codegen.native import Evaluator
from ..tolerances import IMPLICIT_SOLVE_STEPS, MVC_X_CAP, STIFF_STEP

_MVC_CACHE: dict[int, object] = {}


def _sx_first_positive_root(a, b, c):
    """SX twin of :func:`~timescale.planning.phase_sweeps._first_positive_root` (same
    formulas, same branches)."""
    disc = b * b - 4 * a * c
    ok = disc >= 0
    sq = ca.sqrt(ca.fmax(disc, 0))
    qq = -0.5 * (b + ca.if_else(b >= 0, sq, -sq))
    inf = ca.inf
    r1 = ca.if_else(a != 0, qq / ca.if_else(a != 0, a, 1),
                    ca.if_else(b != 0, -c / ca.if_else(b != 0, b, 1), inf))
    r2 = ca.if_else(qq != 0, c / ca.if_else(qq != 0, qq, 1), inf)
    r1 = ca.if_else(ok * (r1 > 0), r1, inf)
    r2 = ca.if_else(ok * (r2 > 0), r2, inf)
    return ca.fmin(r1, r2)


def _recipe(R: int) -> str:
    """What the planner's generated functions for ``R`` rows are made from: this module's
    source and the tolerances' (for :func:`~timescale.codegen.compile.compile_recipe`)."""
    return f"R={R} " + source_hash(sys.modules[__name__], tolerances)


def mvc_function(R: int):
    """Generated-C twin of :func:`~timescale.planning.phase_sweeps.max_velocity_curve` for
    one point: (A, B, C, D, lo, hi, eps, x_velocity) -> x_mvc (``-1`` where even ``s' = 0``
    is infeasible)."""
    if R not in _MVC_CACHE:
        compiled = compile_recipe(lambda: [_mvc_graph(R)], [f"mvc_{R}"], f"mvc_{R}",
                                  _recipe(R))[0]
        _MVC_CACHE[R] = Evaluator(compiled)
    return _MVC_CACHE[R]


def _mvc_graph(R: int) -> ca.Function:
    A, B, C, D, lo, hi, eps = (ca.SX.sym(n, R) for n in ("A", "B", "C", "D", "lo", "hi", "eps"))
    xv = ca.SX.sym("x_velocity")
    pos = [A[r] > eps[r] for r in range(R)]
    neg = [A[r] < -eps[r] for r in range(R)]
    act = [pos[r] + neg[r] for r in range(R)]
    safe = [ca.if_else(act[r], A[r], 1) for r in range(R)]
    top = [ca.if_else(pos[r], hi[r], lo[r]) for r in range(R)]
    bot = [ca.if_else(pos[r], lo[r], hi[r]) for r in range(R)]
    q = [-C[r] / safe[r] for r in range(R)]
    w = [-B[r] / safe[r] for r in range(R)]
    pu = [(top[r] - D[r]) / safe[r] for r in range(R)]
    pl = [(bot[r] - D[r]) / safe[r] for r in range(R)]
    z = ca.inf
    for r in range(R):
        for k in range(R):
            root = _sx_first_positive_root(w[r] - w[k], q[r] - q[k], pu[r] - pl[k])
            z = ca.fmin(z, ca.if_else(act[r] * act[k], root, ca.inf))
        for lim, sign in ((hi[r], 1.0), (lo[r], -1.0)):
            root = _sx_first_positive_root(-sign * B[r], -sign * C[r], sign * (lim - D[r]))
            z = ca.fmin(z, ca.if_else(act[r], ca.inf, root))
    # feasibility at rest: upper bounds >= lower bounds, static rows inside their box
    upper = [ca.if_else(pos[r], (hi[r] - D[r]) / safe[r],
                        ca.if_else(neg[r], (lo[r] - D[r]) / safe[r], ca.inf)) for r in range(R)]
    lower = [ca.if_else(pos[r], (lo[r] - D[r]) / safe[r],
                        ca.if_else(neg[r], (hi[r] - D[r]) / safe[r], -ca.inf)) for r in range(R)]
    umax, umin = ca.mmin(ca.vertcat(*upper)), ca.mmax(ca.vertcat(*lower))
    ok = umin <= umax + 1e-12 * (1 + ca.fabs(umin) + ca.fabs(umax))
    for r in range(R):
        slack = 1e-12 * ca.fabs(hi[r])
        ok = ok * (act[r] + (lo[r] - D[r] <= slack) * (hi[r] - D[r] >= -slack) > 0)
    x = ca.fmin(ca.fmin(z, float(np.sqrt(MVC_X_CAP))) ** 2, xv)
    return ca.Function(f"mvc_{R}", [A, B, C, D, lo, hi, eps, xv], [ca.if_else(ok, x, -1.0)],
                       ["A", "B", "C", "D", "lo", "hi", "eps", "x_velocity"], ["x_mvc"])


# -- the sweeps, generated as C -----------------------------------------------
_STEP_CACHE: dict[int, tuple] = {}


def _bound_expr(xv, c4, lo, hi, eps, R: int, upper: bool):
    """``u_max`` (``upper``) or ``u_min`` at ``s'^2 = xv`` from one point's coefficients
    ``c4 = (A, B, C, D)`` (4R,), as SX; rows with ``|A| <= eps`` give -+1e300."""
    A, B, C, D = (c4[j * R:(j + 1) * R] for j in range(4))
    xv = ca.fmax(xv, 0)
    rest = B * xv + C * ca.sqrt(xv) + D
    up, dn = hi - rest, lo - rest
    big = 1e300
    out = []
    for r in range(R):
        pos, neg = A[r] > eps[r], A[r] < -eps[r]
        safe = ca.if_else(pos + neg, A[r], 1)
        if upper:
            out.append(ca.if_else(pos, up[r] / safe, ca.if_else(neg, dn[r] / safe, big)))
        else:
            out.append(ca.if_else(pos, dn[r] / safe, ca.if_else(neg, up[r] / safe, -big)))
    return ca.mmin(ca.vertcat(*out)) if upper else ca.mmax(ca.vertcat(*out))


def _admissible_expr(xv, c4, lo, hi, eps, R: int):
    """Whether some s'' satisfies every row at ``s'^2 = xv`` (below the MVC), as SX."""
    A, B, C, D = (c4[j * R:(j + 1) * R] for j in range(4))
    rest = B * ca.fmax(xv, 0) + C * ca.sqrt(ca.fmax(xv, 0)) + D
    ok = xv >= 0
    for r in range(R):
        moving = (A[r] > eps[r]) + (A[r] < -eps[r]) > 0
        slack = 1e-12 * ca.fabs(hi[r])
        ok = ok * (moving + (lo[r] - rest[r] <= slack) * (hi[r] - rest[r] >= -slack) > 0)
    lower = _bound_expr(xv, c4, lo, hi, eps, R, False)
    upper = _bound_expr(xv, c4, lo, hi, eps, R, True)
    return ok * (lower <= upper + 1e-12 * (1 + ca.fabs(lower) + ca.fabs(upper)))


def _implicit_solver(R: int, upper: bool) -> ca.Function:
    """``(x0, step, top, c4, lo, hi, eps) -> (y, admissible)``: the implicit Euler step
    ``y = x0 + step 2 u(y)`` solved for ``y`` in ``[0, top]`` (MX, calls compact SX).

    The residual ``g(y) = y - x0 - step 2 u(y)`` is increasing where the step is stiff
    (that is what stiff means here), but ``u`` is a minimum of rows with kinks and huge
    slopes: Newton can jump out of range, so this brackets the root and narrows it by
    :data:`~timescale.tolerances.IMPLICIT_SOLVE_STEPS` Illinois steps (regula falsi,
    halving a twice-kept end), generated as one loop rather than unrolled.
    """
    v = ca.SX.sym("v")
    c4, lo, hi, eps = ca.SX.sym("c4", 4 * R), ca.SX.sym("lo", R), ca.SX.sym("hi", R), \
        ca.SX.sym("eps", R)
    x0, step = ca.SX.sym("x0"), ca.SX.sym("step")
    params = ca.vertcat(x0, step, c4, lo, hi, eps)
    residual = ca.Function("g", [v, params],
                           [v - x0 - step * 2 * _bound_expr(v, c4, lo, hi, eps, R, upper)])
    state = ca.SX.sym("state", 5)
    a, b, ga, gb, side = ca.vertsplit(state)
    m = ca.fmin(ca.fmax((a * gb - b * ga) / ca.if_else(gb != ga, gb - ga, 1), a), b)
    gm = residual(m, params)
    left = (gm < 0) == (ga < 0)          # the root lies in [m, b]
    gb = ca.if_else(left * (side < 0), 0.5 * gb, gb)
    ga = ca.if_else((1 - left) * (side > 0), 0.5 * ga, ga)
    nxt = ca.vertcat(ca.if_else(left, m, a), ca.if_else(left, b, m),
                     ca.if_else(left, gm, ga), ca.if_else(left, gb, gm),
                     ca.if_else(left, -1, 1))
    steps = ca.Function("illinois_step", [state, params], [nxt]).mapaccum(
        "illinois", IMPLICIT_SOLVE_STEPS)
    admissible = ca.Function("admissible", [v, params],
                             [_admissible_expr(v, c4, lo, hi, eps, R)])
    X0, STEP, TOP = ca.MX.sym("x0"), ca.MX.sym("step"), ca.MX.sym("top")
    C4, LO, HI, EPS = ca.MX.sym("c4", 4 * R), ca.MX.sym("lo", R), ca.MX.sym("hi", R), \
        ca.MX.sym("eps", R)
    P = ca.vertcat(X0, STEP, C4, LO, HI, EPS)
    g0, g_top = residual(0, P), residual(TOP, P)
    states = steps(ca.vertcat(0, TOP, g0, g_top, 0), ca.repmat(P, 1, IMPLICIT_SOLVE_STEPS))
    last = states[:, -1]
    root = ca.if_else(ca.fabs(last[2]) <= ca.fabs(last[3]), last[0], last[1])
    # no sign change: the root lies beyond an end of the bracket
    y = ca.if_else(g0 >= 0, 0.0, ca.if_else(g_top <= 0, TOP, root))
    return ca.Function(f"implicit_{'up' if upper else 'dn'}_{R}",
                       [X0, STEP, TOP, C4, LO, HI, EPS], [y, admissible(y, P)])


def step_functions(R: int):
    """RK4 steps of ``dx/ds = 2 u_max`` (forward) and ``2 u_min`` (backward), clamped."""
    if R not in _STEP_CACHE:
        compiled = compile_recipe(lambda: _step_graphs(R), [f"pp_forward_{R}",
                                  f"pp_backward_{R}"], f"phase_plane_{R}", _recipe(R))
        _STEP_CACHE[R] = tuple(Evaluator(f) for f in compiled)
    return _STEP_CACHE[R]


def _step_graphs(R: int) -> list[ca.Function]:
    x = ca.SX.sym("x")
    coef = ca.SX.sym("coef", 12 * R)  # A, B, C, D at the cell's start, middle and end
    lo, hi, eps = ca.SX.sym("lo", R), ca.SX.sym("hi", R), ca.SX.sym("eps", R)
    h = ca.SX.sym("h")


    def bound(xv, point, upper):
        return _bound_expr(xv, coef[4 * point * R:4 * (point + 1) * R], lo, hi, eps, R, upper)

    def admissible(xv, point):
        return _admissible_expr(xv, coef[4 * point * R:4 * (point + 1) * R], lo, hi, eps, R)

    fns = []
    args = [x, coef, lo, hi, eps, h]
    names = ["x", "coef", "lo", "hi", "eps", "h"]
    for name, upper in (("pp_forward", True), ("pp_backward", False)):
        k1 = 2 * bound(x, 0, upper)
        k2 = 2 * bound(x + 0.5 * h * k1, 1, upper)
        k3 = 2 * bound(x + 0.5 * h * k2, 1, upper)
        k4 = 2 * bound(x + h * k3, 2, upper)
        # A stage above the MVC reads bounds that mean nothing there (the lower bound
        # above the upper, one of them huge): the step falls back to explicit Euler from
        # its start, which lies under the MVC; the clamp then puts it back on the MVC.
        stages_ok = (admissible(x + 0.5 * h * k1, 1) * admissible(x + 0.5 * h * k2, 1)
                     * admissible(x + h * k3, 2))
        explicit = ca.if_else(stages_ok, x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), x + h * k1)
        # Near a zero-inertia point the bound is stiff in x (d u / d x ~ 1/a1).
        # There the step is implicit Euler with Richardson extrapolation (two half
        # steps against one full step): second order, L-stable, and it never
        # evaluates the bound at the step's start, where a1 may vanish exactly.
        y = ca.SX.sym("y")
        stiff = 0
        for point, xv in ((0, x), (1, x + 0.5 * h * k1), (2, x + h * k3)):
            slope = ca.jacobian(2 * bound(y, point, upper), y)
            stiff = stiff + (h * ca.substitute(slope, y, xv) < -STIFF_STEP)
        stiff = stiff > 0

        # One Euler step with the bound at the node that decides the transition: the
        # start for the forward sweep (reachability), the target for the backward one
        # (controllability: from x at s_k, braking as hard as s_k allows).  Where the
        # integrated step collapses to under half of it, the step started on a
        # degenerate point of the MVC (there u_min = u_max may force an acceleration the
        # backward extremal cannot carry through a whole cell) and this one is used;
        # the certification of the cells then checks whatever results.
        euler = x + h * 2 * bound(x, 0 if upper else 2, upper)
        f_explicit = ca.Function(f"{name}_rk4_{R}", args, [explicit, stiff, euler], names,
                                 ["x_next", "stiff", "euler"])
        # the implicit step (MX: its solver is a loop, not unrolled), run only where the
        # explicit one is flagged stiff
        mx = [ca.MX.sym(n_, a.shape[0]) for n_, a in zip(names, args)]
        mcap = ca.MX.sym("cap")
        X, COEF, LO, HI, EPS, H = mx
        point = {p: COEF[4 * p * R:4 * (p + 1) * R] for p in range(3)}
        solve = _implicit_solver(R, upper)
        start = ca.Function(f"bound_{name}_{R}", [x, coef, lo, hi, eps],
                            [bound(x, 0, upper)])
        top = 2 * ca.fmax(ca.fmax(X, mcap), 1e-300)
        full, ok_full = solve(X, H, top, point[2], LO, HI, EPS)
        half, ok_half = solve(X, 0.5 * H, top, point[1], LO, HI, EPS)
        halves, ok_halves = solve(half, 0.5 * H, top, point[2], LO, HI, EPS)
        # extrapolate only where the two estimates agree (to 10 %); where the bound
        # changes too fast in the cell for that, the two half steps are the estimate;
        # an implicit solution above the MVC at the cell's middle makes the half steps
        # meaningless: the full step is then the estimate, clamped to the cap after
        agree = ca.fabs(halves - full) <= 0.1 * ca.fmax(halves, 1e-300)
        extrapolated = ca.if_else(agree, 2 * halves - full, halves)
        richardson = ca.if_else(ok_full * ok_half * ok_halves, extrapolated, ca.if_else(
            full > 0, full, X + H * 2 * start(X, COEF, LO, HI, EPS)))
        f_implicit = ca.Function(f"{name}_implicit_{R}", [*mx, mcap], [richardson],
                                 [*names, "cap"], ["x_next"])
        rk, st, eu = f_explicit(*mx)
        free = ca.fmax(ca.if_else(st, f_implicit(*mx, mcap), rk, True), 0)
        plausible = (eu > 0) * (eu <= 1e3 * ca.fmax(mcap, mx[0]))  # (not a row's 1e300)
        free = ca.if_else(plausible * (free < 0.5 * eu), eu, free)
        fns.append(ca.Function(f"{name}_{R}", [*mx, mcap], [ca.fmin(free, mcap), free, st],
                               [*names, "cap"], ["x_next", "x_free", "stiff"]))
    return fns


_SWEEP_KERNEL: list = []


def sweep_kernel():
    """The hand-written C sweep (``sweep_kernel.c``: the same step as :func:`step_functions`'
    graphs, evaluating a branch only when taken), or None without a C compiler."""
    if not _SWEEP_KERNEL:
        lib = compile_c(Path(__file__).with_name("sweep_kernel.c"))
        if lib is not None:
            lib.ts_sweep.restype = None
            lib.ts_sweep.argtypes = ([ctypes.c_longlong] * 2 + [ctypes.c_int, ctypes.c_double]
                                     + [ctypes.c_void_p] * 6 + [ctypes.c_double,
                                                                ctypes.c_longlong]
                                     + [ctypes.c_void_p] * 3)
        _SWEEP_KERNEL.append(lib)
    return _SWEEP_KERNEL[0]
