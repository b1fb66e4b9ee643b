"""Algorithm 3's re-planner as C99, beside the exported step (``export-c --algorithm alg3``).

:func:`replanner_c` writes ``ts_replan(&state)``: the minimum-time profile of the
controller's model - the one ``ts_set_model`` last set, which the step's data hold - from
the reference's ``(s, s')`` to the end, handed to the step as :func:`ts_set_profile` would
(Algorithm 2's filter restarts).  It is
:meth:`timescale.planning.replanner.Replanner.profile` in C: the plan's grid nodes from
``s`` on, the rows of the torque limits (times the headroom), the joint-velocity and the
joint-acceleration limits generated as CasADi code over the step's own path data and
model parameters; the maximum velocity curve, the sweeps and the cells of the planner
core (:mod:`timescale.planning.core`: ``core.h``, ``mvc_kernel.c``, ``sweep_kernel.c``,
``assemble_kernel.c``, the same files) and the crossing nodes inserted as
:func:`timescale.planning.assembly.assemble` does (``replan.c``).

Limits beyond the joints' (a tool speed, a constraint of your own) are not exported:
:func:`replanner_c` refuses them.  ``tests/test_export_replanner.py`` holds the C to the
Python re-planner (1e-10) from several states and estimated models.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import TimescaleError
from ..planning.constraint_kinds import JointAcceleration, JointTorque, JointVelocity
from ..planning.constraints import PathConstraints
from ..planning.core import HEADER
from ..planning.core import HERE as CORE_DIR
from ..planning.replanner import Replanner
from ..simulation.closed_loop import _unpack
from ..simulation.loop_config import LoopConfig, loop_parameters
from ..tolerances import (
    CROSSING_STEPS,
    IMPLICIT_SOLVE_STEPS,
    MVC_TOUCH_RELATIVE,
    MVC_X_CAP,
    MVC_ZERO_RELATIVE,
    ON_CURVE_RELATIVE,
    ROUND_OFF_RELATIVE,
    STIFF_STEP,
)

REPLAN_API = """
/* Algorithm 3's re-planner (exported with --algorithm alg3): the minimum-time profile of
 * the model ts_set_model last set (the exported one before any), from the reference's
 * (s, s') to sf, on the plan's grid from s on ({nodes} nodes: the nominal grid and its
 * zero-inertia points), at {headroom!r} x the torque limits, handed to the step (x_f
 * restarts at 0).  A speed s' above what the model can still stop from in time starts
 * the profile at the highest one it can (the reference keeps its s': Algorithm 2 brings
 * it down, status 2 while its bounds conflict); a negative s' is rest.  The profile is a
 * reference, as the simulator's re-plans are: made at the nodes, not certified between
 * them as plan()'s are (its cubic cells may pass the limits next to a crossing or a
 * path's end, where Algorithm 2's bounds hold the torques).  Returns 0 (a new profile is
 * in place), 1 (within 3 cells of the end: nothing to re-plan), -1 (the model admits no
 * motion from here: the profile is kept), -2 (s outside [TS_S0, TS_SF], a NaN, or no
 * room).  It takes milliseconds (bench_adaptive: 1-4 ms from the path's start): run it
 * beside the servo loop, between samples or in another thread under the lock that
 * serialises every ts_ call.  ts_replan_profile computes it without handing it over
 * (the arrays as ts_set_profile takes them, cells <= TS_PROFILE_CAPACITY).  Static work
 * arrays of about {kb} kB. */
int ts_replan(ts_state *state);
int ts_replan_profile(const ts_state *state, int *cells, double *s, double *xa, double *xb,
                      double *da, double *db);
"""


def _kinds(constraints) -> tuple[list, JointVelocity | None]:
    """The row constraints in the planner's order, and the velocity limit (if any);
    refuses what the exported rows do not know."""
    rows, velocity = [], None
    for c in constraints.kinds:
        if isinstance(c, (JointTorque, JointAcceleration)):
            rows.append(c)
        elif isinstance(c, JointVelocity):
            velocity = c if c.joints.size else None
        else:
            raise TimescaleError(f"export-c: Algorithm 3's re-planner exports joint torque, "
                                 f"velocity and acceleration limits, not {c.kind!r}")
    return rows, velocity


def rows_function(cfg: LoopConfig, constraints) -> ca.Function:
    """``(s, p) -> (A, B, C, D, g, dg)``: the rows of ``constraints``' kinds at ``s`` for
    the model held in the step's data ``p`` (torque rows from the parametric projection,
    acceleration rows ``(f', f'', 0, 0)``), and the velocity limit's ``g = f'_j^2``,
    ``dg = 2 f'_j f''_j`` per limited joint (at least one entry, unused if none)."""
    rows, velocity = _kinds(constraints)
    n = cfg.n
    s = ca.SX.sym("s")
    p = ca.SX.sym("p", loop_parameters(cfg).size)
    path_at, *_, model = _unpack(cfg, p)
    if model is None:
        raise TimescaleError("export-c: the re-planner reads the controller's model as data "
                             "(Algorithm 3: cfg.model_parameters)")
    f, fd, fdd = path_at(s)
    a1, a2, a3, a4 = cfg.model.parametric_projection_function()(f, fd, fdd, *model)
    zero = ca.SX.zeros(n)
    blocks = [(a1, a2, a3, a4) if isinstance(c, JointTorque) else (fd, fdd, zero, zero)
              for c in rows]
    A, B, C, D = (ca.vertcat(*(b[i] for b in blocks)) for i in range(4))
    joints = [] if velocity is None else [int(j) for j in velocity.joints]
    g = ca.vertcat(*(fd[j] * fd[j] for j in joints)) if joints else ca.SX.zeros(1)
    dg = ca.vertcat(*(2 * fd[j] * fdd[j] for j in joints)) if joints else ca.SX.zeros(1)
    return ca.Function("ts_replan_rows", [s, p], [A, B, C, D, g, dg], ["s", "p"],
                       ["A", "B", "C", "D", "g", "dg"])


def _array(name: str, values, ctype: str = "double") -> str:
    values = np.ravel(values)
    if values.size == 0:
        values = np.zeros(1)
    body = ", ".join(repr(float(v)) if ctype == "double" else str(int(v)) for v in values)
    return f"static const {ctype} {name}[{values.size}] = {{{body}}};\n"


def replanner_c(cfg: LoopConfig, constraints, grid: int, headroom: float,
                rows_fn: ca.Function) -> tuple[str, str]:
    """``(header, source)`` of the re-planner (module doc) for the nominal plan's
    ``constraints`` and ``grid`` and the re-plans' ``headroom``; ``rows_fn``
    (:func:`rows_function`) must already be in the same CasADi code generator, and the
    source goes after the step, the estimator and :func:`kernel_sources`."""
    replanner = Replanner(constraints, grid, headroom)
    _, velocity = _kinds(constraints)
    limits = replanner.limits
    # the boxes at the re-plans' limits (they do not vary along the path)
    cons = PathConstraints(constraints.dynamics, limits, constraints.extra)
    sample = cons.rows(np.array([constraints.dynamics.path.s0]))
    R = sample.n_rows
    joints = [] if velocity is None else list(velocity.joints)
    vmax2 = (np.asarray(velocity.limits)[joints] ** 2) if joints else np.zeros(1)
    sz = {k: max(getattr(rows_fn, f"sz_{k}")(), 1) for k in ("arg", "res", "iw", "w")}
    nodes = np.asarray(replanner.nodes, float)
    defines = "\n".join([
        "/* ---- Algorithm 3's re-planner: its data, then replan.c ---- */",
        f"#define TR_R {R}", f"#define TR_NODES {nodes.size}", f"#define TR_VEL {len(joints)}",
        f"#define TR_MIN_CELL {float(replanner.min_cell)!r}",
        # s'^2 at the end; -1 for a free end ("max": on the limit curve, as plan())
        f"#define TR_X_END {-1.0 if limits.free[1] else limits.x_ends()[1]!r}",
        f"#define TR_MVC_ZERO {MVC_ZERO_RELATIVE!r}",
        f"#define TR_MVC_X_CAP {MVC_X_CAP!r}",
        f"#define TR_ROUND_OFF {ROUND_OFF_RELATIVE!r}",
        f"#define TR_ON_CURVE {ON_CURVE_RELATIVE!r}",
        f"#define TR_MVC_TOUCH {MVC_TOUCH_RELATIVE!r}",
        f"#define TR_STIFF_STEP {STIFF_STEP!r}",
        f"#define TR_SOLVE_STEPS {IMPLICIT_SOLVE_STEPS}",
        f"#define TR_CROSSING_STEPS {CROSSING_STEPS}",
        *(f"#define TR_SZ_{k.upper()} {v}" for k, v in sz.items()), ""])
    data = (_array("tr_nodes", nodes) + _array("tr_lo", sample.lo) + _array("tr_hi", sample.hi)
            + _array("tr_eps", constraints.zero_inertia_eps) + _array("tr_vmax2", vmax2))
    source = defines + data + (Path(__file__).with_name("replan.c")).read_text()
    kb = 8 * (2 * (nodes.size + 1) * (4 * R + 3) + (nodes.size + 1) * (4 * R + 3 + 12 * R + 40)
              ) // 1000
    header = REPLAN_API.format(nodes=nodes.size, headroom=float(headroom), kb=kb)
    return header, source


def kernel_sources() -> str:
    """The planner core's header and the sources the re-planner calls (the MVC, the sweeps,
    the cells), as one text: the header once, in place of their ``#include "core.h"``."""
    header = (CORE_DIR / HEADER).read_text()
    include = f'#include "{HEADER}"'
    return header + "\n" + "".join(
        (CORE_DIR / name).read_text().replace(include, "") + "\n"
        for name in ("mvc_kernel.c", "sweep_kernel.c", "assemble_kernel.c"))
