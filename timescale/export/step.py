"""The on-line part of a plan as self-contained C99 for a real controller.

:func:`export_c` writes ``timescale_online.c`` and ``timescale_online.h``: the
primary controller (``b1, b2`` from the projection's ``a1..a4``), the bounds of
eqs. (10)-(13), the secondary loop (Algorithm 2, Algorithm 1 or nominal execution)
and the reference profile, with the plan's path and profile as a constant table.
The code is CasADi's code generation of the same symbolic step the simulator runs
(its sampled mode), plus a small wrapper: no CasADi runtime, no allocation (the work
arrays are static, sized when the file is written), no exceptions - a status code.

Interface (``timescale_online.h``)::

    void ts_init(ts_state *state);                 /* s = s0, s' = s'_n(s0), x_f = 0 */
    int  ts_step(ts_state *state, const double *q, const double *qd, double dt,
                 ts_output *out);                  /* one sample: tau command and the */
                                                   /* reference's s, s', s'' */
    int  ts_set_profile(const ts_state *state, int cells, const double *s,
                        const double *xa, const double *xb, const double *da,
                        const double *db);                     /* a new profile, as data */

With ``--algorithm alg3`` the controller's model is data (``ts_set_model``) and
Algorithm 3's estimator comes with it (:mod:`timescale.export.estimator`)::

    int  ts_estimator_feed(const double *q, const double *qd, const double *tau);
    int  ts_estimate_model(const double *phi, double *model);  /* for ts_set_model */

``ts_step`` returns (and writes to ``out->status``) :data:`STATUS`: 0 following,
1 arrived (the reference rests at ``sf``), 2 the bounds conflicted (no ``s''`` kept
every torque in its limits; the conflict rule chose one); and refuses a sample it must not
follow, leaving the reference as it was with ``tau`` 0: -1 a NaN or infinite measurement
or ``dt`` not > 0, -2 a state no step leaves (not finite, ``s`` outside ``[s0, sf]``,
``s' < 0``), -3 a measurement farther from the last accepted one than
:data:`~timescale.tolerances.MEASUREMENT_JUMP_FACTOR` times the joint's velocity bound
allows in the time between (:mod:`timescale.export.guards`), -4 a step whose numbers
overflow.
``out->tau`` is the controller's command, not clipped to the torque limits.
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import TimescaleError
from ..online.controllers import controller_terms
from ..online.estimation import RecursiveEstimator
from ..simulation.closed_loop import _law_terms, _settled, _unpack, controller_model, sample_update
from ..simulation.loop_config import LoopConfig, _layout, initial_state, loop_parameters
from ..simulation.loop_data import ProfileData, SplineData
from .c_file import check_estimate, checked_text, write_all
from .estimator import estimator_c, rls_source, rows_function
from .guards import guard_terms
from .replanner import kernel_sources, replanner_c
from .replanner import rows_function as replan_rows

#: ``ts_step``'s return values (the header's ``TS_FOLLOWING`` ... ``TS_OVERFLOW``).
STATUS = {"following": 0, "arrived": 1, "conflict": 2, "bad input": -1, "bad state": -2,
          "jump": -3, "overflow": -4}


def online_function(cfg: LoopConfig) -> ca.Function:
    """``(q, qd, state, dt, p) -> (state_next, tau, s'', s''_min, s''_max, gamma, status)``:
    one sample of the controller side of the sampled loop (``state = (s, s', x_f)``),
    the same expressions as :func:`timescale.simulation.closed_loop.build_step`."""
    cfg = dataclasses.replace(cfg, parametric_plant=False)  # the plant is not exported
    n = cfg.n
    p = ca.SX.sym("p", loop_parameters(cfg).size)
    path_at, nominal, kp, kv, eps, snap_coef, _, constants, model = _unpack(cfg, p)
    ctrl_model = controller_model(cfg, model)
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    state, dt = ca.SX.sym("state", 3), ca.SX.sym("dt")
    s, sd, xf = state[0], state[1], state[2]

    def ctrl(s_, sd_, q_, v_):
        f, fd, fdd = path_at(s_)
        return controller_terms(cfg.controller, ctrl_model, kp, kv, f, fd, fdd, sd_, q_, v_)

    sdd, xf_dot, tau, extra = _law_terms(cfg, ctrl, nominal, eps, q, qd, s, sd, xf, constants)
    sf = cfg.path.sf
    s1, sd1, xf1 = sample_update(cfg, nominal, s, sd, xf, sdd, xf_dot, dt, constants)
    s1, sd1 = _settled(s, s1, sd1, sf, ca.fmax(snap_coef[0] * dt**2, snap_coef[1]))
    status = ca.if_else(s >= sf, STATUS["arrived"],
                        ca.if_else(extra[0] > extra[1], STATUS["conflict"], STATUS["following"]))
    return ca.Function("ts_online_step", [q, qd, state, dt, p],
                       [ca.vertcat(s1, sd1, xf1), tau, sdd, extra[0], extra[1], extra[2],
                        status],
                       ["q", "qd", "state", "dt", "p"],
                       ["state_next", "tau", "sddot", "sddot_min", "sddot_max", "gamma",
                        "status"])


def export_parameters(cfg: LoopConfig) -> np.ndarray:
    """:func:`~timescale.simulation.closed_loop.loop_parameters` of the controller side (the end
    snap's coefficient of ``dt^2`` is data: the exported step takes ``dt`` at run time)."""
    return loop_parameters(dataclasses.replace(cfg, parametric_plant=False)).copy()


_HEADER = """\
{title}
 */
#ifndef TIMESCALE_ONLINE_H
#define TIMESCALE_ONLINE_H
#ifdef __cplusplus
extern "C" {{
#endif

#define TS_N {n}              /* joints */
#define TS_S0 {s0!r}
#define TS_SF {sf!r}

typedef struct {{ double s, sdot, xf; }} ts_state;   /* the reference and Algorithm 2's filter */

typedef struct {{
  double tau[TS_N];         /* torque command ({tau_unit}): NOT clipped to the torque
                               limits - where the bounds conflict (status 2) it may exceed
                               them; clip it to the actuators' limits or stop */
  double s, sdot, sddot;    /* the reference after the step, and the s'' it took */
  double sddot_min, sddot_max, gamma;
  int status;               /* ts_step's return value, below */
}} ts_output;

/* ts_step's status.  A negative one refuses the sample: *state (the reference) is left as
 * it was, out->s and out->sdot are its s and s', out->tau is 0 - no command: hold your
 * last one or stop, as your machine needs - and the measurement is not remembered. */
#define TS_FOLLOWING 0      /* following the profile */
#define TS_ARRIVED 1        /* arrived: the reference rests at TS_SF (a plan with a free
                               or non-zero end speed arrives moving: from then on out->tau
                               brakes the robot to rest at q(TS_SF), bounded by no limit -
                               hand over to a stop of your own there) */
#define TS_CONFLICT 2       /* the bounds conflicted: no s'' kept every torque within its
                               limits, the conflict rule chose one (tau may exceed them) */
#define TS_BAD_INPUT (-1)   /* a NaN or infinite q or q', or dt not a number in
                               (0, TS_DT_MAX] */
#define TS_BAD_STATE (-2)   /* *state is none ts_init or ts_step leaves: s, s' or x_f not
                               finite, s outside [TS_S0, TS_SF], s' < 0 (ts_init again) */
#define TS_JUMP (-3)        /* the measurement is beyond the joints' speeds: some
                               |q_i - q_i(last accepted sample)| > TS_JUMP_FACTOR v_i (time
                               since that sample), or |q'_i| > TS_JUMP_FACTOR v_i */
#define TS_OVERFLOW (-4)    /* the step's numbers overflowed (NaN or inf torque or
                               reference): a model or measurement beyond any robot's */
/* Checked in that order.  v_i ({speed_unit}, per joint; -1: not checked):
 * {vel_why}.
 * The first sample after ts_init has no last one to compare with.  A different factor:
 * compile with -DTS_JUMP_FACTOR=... */
#define TS_VELOCITY_BOUNDS {{ {vel} }}
#ifndef TS_JUMP_FACTOR
#define TS_JUMP_FACTOR {jump}
#endif
/* The longest sample period (s) taken: the longest at which the gains keep the tracking
 * error stable (below), at least the plan's own dt; a longer one is refused (dt = 10 moved
 * the reference to the path's end in one call).  Another: -DTS_DT_MAX=... */
#ifndef TS_DT_MAX
#define TS_DT_MAX {dt_max}
#endif

/* At the path's start: s = s0, s' = the plan's start speed (s'_n(s0) = {sd0!r}), x_f = 0;
 * and the exported plan's profile again, if ts_set_profile replaced it.  Not
 * thread-safe: every ts_ function shares static state - call them from one thread, or
 * hold one lock around each call. */
void ts_init(ts_state *state);

/* One sample: measured q, q' (TS_N each), the sample period dt (s: the time since the last
 * call) - returns the status (TS_FOLLOWING ... TS_OVERFLOW above).  On the exact model,
 * the gains keep the tracking error stable (linearised, the torque held over the sample)
 * for dt up to {dt_stable} s. */
int ts_step(ts_state *state, const double *q, const double *qd, double dt, ts_output *out);

/* A new velocity profile as data, at any sample (a re-plan from outside: Algorithm 3's
 * beside the controller, or a host that plans again): `cells` cubic Hermite cells of
 * s'^2 over the nodes s[0] < ... < s[cells] (s[cells] = TS_SF; TS_S0 <= s[0] <= state->s:
 * a re-plan starts at or behind where the reference is - one that starts ahead of it
 * would leave the reference at rest short of it), with s'^2 at each cell's start and end
 * (xa, xb, >= 0) and its slope d(s'^2)/ds there (da, db) - a timescale PathProfile's s,
 * xa, xb, da, db (arrays of cells + 1 and cells values).  At most TS_PROFILE_CAPACITY
 * cells.  Returns 0, or -1 (keeping the profile it had) for a bad value.  The reference
 * (s, s', x_f) stays the caller's state: ts_step goes on from it (Algorithm 3 restarts
 * x_f at 0 with each re-plan). */
#define TS_PROFILE_CAPACITY {capacity}
int ts_set_profile(const ts_state *state, int cells, const double *s, const double *xa,
                   const double *xb, const double *da, const double *db);
{model_api}
#ifdef __cplusplus
}}
#endif
#endif
"""

_MODEL_API = """
/* The controller's model as data (exported with --algorithm alg3: Algorithm 2 whose model
 * an estimator beside it may replace at any sample).  TS_MODEL_PARAMETERS doubles: per link,
 * in joint order, its mass (kg), centre of mass (3, m, in the joint frame) and inertia
 * about it (xx, xy, xz, yy, yz, zz; kg m^2), then the viscous friction per joint.  Returns
 * 0, or -1 (and keeps the model it had) for what is no rigid body: a value not finite or
 * beyond 1e12, a mass not > 0, an inertia about the centre of mass not positive
 * semi-definite, a negative friction.  ts_reset_model sets the exported model again
 * (ts_init leaves the model as it is). */
#define TS_MODEL_PARAMETERS {m}
int ts_set_model(const double *model);
void ts_reset_model(void);
"""

_MODEL_WRAPPER = """
static double ts_model0[TS_MODEL_PARAMETERS];   /* the exported model, for ts_init */
static int ts_model_saved = 0;

void ts_reset_model(void) {{
  int i;
  if (ts_model_saved)
    for (i = 0; i < TS_MODEL_PARAMETERS; ++i) TS_P[{offset} + i] = ts_model0[i];
}}

int ts_set_model(const double *model) {{
  int i;
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i)
    if (!isfinite(model[i]) || fabs(model[i]) > 1e12) return -1;
  for (i = 0; i < {links}; ++i) {{
    const double *l = model + 10 * i;   /* m, c (3), xx, xy, xz, yy, yz, zz about c */
    double xx = l[4], xy = l[5], xz = l[6], yy = l[7], yz = l[8], zz = l[9];
    double tr = xx + yy + zz, tol2 = 1e-9 * tr * tr, tol3 = 1e-9 * tr * tr * tr;
    double det = xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz);
    if (!(l[0] > 0.0)) return -1;
    /* a rigid body: its inertia about its centre of mass positive semi-definite */
    if (xx < 0.0 || yy < 0.0 || zz < 0.0 || xx * yy - xy * xy < -tol2
        || xx * zz - xz * xz < -tol2 || yy * zz - yz * yz < -tol2 || det < -tol3)
      return -1;
  }}
  for (i = 0; i < {links}; ++i)
    if (model[10 * {links} + i] < 0.0) return -1;   /* friction */
  if (!ts_model_saved) {{
    for (i = 0; i < TS_MODEL_PARAMETERS; ++i) ts_model0[i] = TS_P[{offset} + i];
    ts_model_saved = 1;
  }}
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i) TS_P[{offset} + i] = model[i];
  return 0;
}}
"""

_PROFILE_WRAPPER = """
/* The profile block of TS_P, as loop_data.ProfileData.pack lays it out: the nodes padded
 * past the end to the capacity, the integers 0..capacity (left as they are), per cell its
 * xa, xb, da, db, width and start (the last cell repeated to the capacity), the count. */
static double ts_profile0[{size}];   /* the exported plan's profile block */
static int ts_profile_saved = 0;

static void ts_restore_profile(void) {{
  int i;
  if (ts_profile_saved)
    for (i = 0; i < {size}; ++i) TS_P[{offset} + i] = ts_profile0[i];
}}

int ts_set_profile(const ts_state *state, int cells, const double *s, const double *xa,
                   const double *xb, const double *da, const double *db) {{
  double *grid = TS_P + {offset}, *rows = grid + 2 * ({cap} + 1), span;
  int i;
  if (cells < 1 || cells > {cap}) return -1;
  if (!isfinite(s[0]) || s[0] < TS_S0 - 1e-12 * (1.0 + fabs(TS_S0))) return -1;
  if (!(s[0] <= state->s + 1e-12 * (1.0 + fabs(state->s)))) return -1;
  if (!(fabs(s[cells] - TS_SF) <= 1e-9 * (1.0 + fabs(TS_SF)))) return -1;
  for (i = 0; i < cells; ++i)
    if (!(s[i + 1] > s[i]) || !isfinite(s[i + 1]) || !isfinite(da[i]) || !isfinite(db[i])
        || !(xa[i] >= 0.0) || !(xb[i] >= 0.0) || !isfinite(xa[i]) || !isfinite(xb[i]))
      return -1;
  if (!ts_profile_saved) {{
    for (i = 0; i < {size}; ++i) ts_profile0[i] = TS_P[{offset} + i];
    ts_profile_saved = 1;
  }}
  span = s[cells] - s[0];
  if (span < 1.0) span = 1.0;
  for (i = 0; i <= {cap}; ++i) {{
    int c = i < cells ? i : cells - 1;
    grid[i] = i <= cells ? s[i] : s[cells] + span * (double)(i - cells);
    rows[6 * i] = xa[c]; rows[6 * i + 1] = xb[c]; rows[6 * i + 2] = da[c];
    rows[6 * i + 3] = db[c]; rows[6 * i + 4] = s[c + 1] - s[c]; rows[6 * i + 5] = s[c];
  }}
  rows[6 * ({cap} + 1)] = (double)cells;
  return 0;
}}
"""

_WRAPPER = """
/* ---- the wrapper: static work arrays, the plan as data, the interface ---- */
#include "timescale_online.h"

static double TS_P[{np}] = {{
{data}
}};
static const casadi_real *ts_arg[{sz_arg}];
static casadi_real *ts_res[{sz_res}];
static casadi_int ts_iw[{sz_iw}];
static casadi_real ts_w[{sz_w}];

static void ts_restore_profile(void);

/* the jump check: per joint its speed bound, the last accepted measurement and the time
 * since it (the sum of the refused samples' dt) */
static const double ts_vmax[TS_N] = TS_VELOCITY_BOUNDS;
static double ts_q_last[TS_N], ts_since = 0.0;
static int ts_have_last = 0;

void ts_init(ts_state *state) {{
  ts_restore_profile();
  ts_have_last = 0;
  ts_since = 0.0;
  state->s = TS_S0;
  state->sdot = {sd0!r};
  state->xf = 0.0;
}}

static int ts_refuse(ts_output *out, int status, double dt) {{
  int i;
  for (i = 0; i < TS_N; ++i) out->tau[i] = 0.0;
  if (dt > 0.0 && isfinite(dt)) ts_since += dt;
  out->status = status;
  return status;
}}

int ts_step(ts_state *state, const double *q, const double *qd, double dt, ts_output *out) {{
  double x[3], x1[3], sdd, smin, smax, gamma, status;
  int i, bad = !(dt > 0.0) || !isfinite(dt) || dt > TS_DT_MAX;
  for (i = 0; i < TS_N; ++i) bad = bad || !isfinite(q[i]) || !isfinite(qd[i]);
  out->s = state->s; out->sdot = state->sdot; out->sddot = 0.0;
  out->sddot_min = out->sddot_max = out->gamma = 0.0;
  if (bad) return ts_refuse(out, TS_BAD_INPUT, dt);
  if (!(state->s >= TS_S0 && state->s <= TS_SF && state->sdot >= 0.0)
      || !isfinite(state->sdot) || !isfinite(state->xf))
    return ts_refuse(out, TS_BAD_STATE, dt);
  for (i = 0; i < TS_N; ++i)
    if (ts_vmax[i] >= 0.0 && (fabs(qd[i]) > TS_JUMP_FACTOR * ts_vmax[i]
        || (ts_have_last && fabs(q[i] - ts_q_last[i])
            > TS_JUMP_FACTOR * ts_vmax[i] * (ts_since + dt))))
      return ts_refuse(out, TS_JUMP, dt);
  x[0] = state->s; x[1] = state->sdot; x[2] = state->xf;
  ts_arg[0] = q; ts_arg[1] = qd; ts_arg[2] = x; ts_arg[3] = &dt; ts_arg[4] = TS_P;
  ts_res[0] = x1; ts_res[1] = out->tau; ts_res[2] = &sdd; ts_res[3] = &smin;
  ts_res[4] = &smax; ts_res[5] = &gamma; ts_res[6] = &status;
  bad = ts_online_step(ts_arg, ts_res, ts_iw, ts_w, 0) != 0;
  bad = bad || !isfinite(x1[0]) || !isfinite(x1[1]) || !isfinite(x1[2]);
  for (i = 0; i < TS_N; ++i) bad = bad || !isfinite(out->tau[i]);
  if (bad) return ts_refuse(out, TS_OVERFLOW, dt);   /* nothing is followed */
  for (i = 0; i < TS_N; ++i) ts_q_last[i] = q[i];
  ts_have_last = 1;
  ts_since = 0.0;
  state->s = x1[0]; state->sdot = x1[1]; state->xf = x1[2];
  out->s = x1[0]; out->sdot = x1[1]; out->sddot = sdd;
  out->sddot_min = smin; out->sddot_max = smax; out->gamma = gamma;
  out->status = (int)status;
  return out->status;
}}
"""


def export_c(cfg: LoopConfig, out_dir: str | Path,
             estimator: RecursiveEstimator | None = None,
             replan: tuple[Any, int, float] | None = None) -> dict[str, Any]:
    """Write ``timescale_online.c`` / ``.h`` for ``cfg`` (its model, path, profile,
    controller, gains and secondary loop) into ``out_dir``; return what was written.

    ``estimator``: Algorithm 3's (:meth:`timescale.simulation.adaptive.Adaptation.estimator`, at the
    export's ``dt``), written beside the step (:mod:`timescale.export.estimator`); it
    needs the model as data (``cfg.model_parameters``), which its estimates replace.
    ``replan``: ``(constraints, grid, headroom)`` of the nominal plan - Algorithm 3's
    re-planner, written beside them (:mod:`timescale.export.replanner`; ``cfg``'s profile
    table must hold a re-plan: :func:`timescale.simulation.adaptive.adaptive_config`)."""
    if cfg.delay or cfg.noise != (0.0, 0.0) or cfg.disturbance is not None:
        raise TimescaleError("export-c writes the controller side only: delay, noise and "
                             "disturbance belong to the simulated plant")
    if (estimator is not None or replan is not None) and cfg.model_parameters is None:
        raise TimescaleError("export-c: an estimator needs the controller's model as data "
                             "(Algorithm 3: cfg.model_parameters)")
    terms = guard_terms(cfg)   # (refuses gains that are unstable at cfg.dt)
    out = Path(out_dir)
    check_estimate(cfg, None if replan is None else replan[1])   # before generating
    fn = online_function(cfg)
    gen = ca.CodeGenerator("ts_online_gen.c", {"with_header": False, "main": False,
                                                "mex": False})
    gen.add(fn)
    rows = None if estimator is None else rows_function(estimator)
    if rows is not None:
        gen.add(rows)
    planner = None
    if replan is not None:
        side = dataclasses.replace(cfg, parametric_plant=False)
        rows_fn = replan_rows(side, replan[0])
        planner = rows_fn
        gen.add(rows_fn)
    code = gen.dump()
    p = export_parameters(cfg)
    data = "\n".join(textwrap.wrap(", ".join(repr(float(v)) for v in p), 96,
                                   initial_indent="  ", subsequent_indent="  "))
    sd0 = float(initial_state(cfg)[2 * cfg.n + 1])
    model = cfg.model_parameters is not None
    m = 0 if not model else int(np.asarray(cfg.model_parameters).size)
    est_header, est_source = ("", "") if rows is None else estimator_c(estimator, rows)
    plan_header, plan_source = (("", "") if planner is None else
                                replanner_c(cfg, replan[0], replan[1], replan[2], planner))
    title = textwrap.fill(
        f"The on-line time scaling of one timescale plan ({cfg.name}), exported by "
        f"`timescale export-c`: robot {cfg.model.name!r}, path {cfg.path.name!r}, "
        f"controller {cfg.controller}, {_describe(cfg, rows is not None)}.  C99, no "
        "allocation, no library but libm (timescale/export/step.py).  Compile without "
        "-ffast-math: the checks on the inputs for NaN need IEEE comparisons.  One export "
        "per program: its names are not prefixed.", 88, initial_indent="/* ",
        subsequent_indent=" * ")
    header = _HEADER.format(title=title, n=cfg.n, **terms,
                            s0=cfg.path.s0, sf=cfg.path.sf, sd0=sd0,
                            model_api=((_MODEL_API.format(m=m) if model else "") + est_header
                                       + plan_header),
                            capacity=_layout(cfg)[1])
    wrapper = _WRAPPER.format(np=p.size, data=data, sz_arg=fn.sz_arg(), sz_res=fn.sz_res(),
                              sz_iw=max(fn.sz_iw(), 1), sz_w=max(fn.sz_w(), 1), sd0=sd0)
    if model:  # the model is the last block of the step's data (loop_parameters)
        wrapper += _MODEL_WRAPPER.format(links=cfg.n, offset=p.size - m)
    path_cap, prof_cap = _layout(cfg)
    wrapper += _PROFILE_WRAPPER.format(
        offset=0 if path_cap is None else SplineData.size(path_cap, cfg.n), cap=prof_cap,
        size=ProfileData.size(prof_cap))
    if rows is not None:
        wrapper += "\n" + rls_source() + est_source
    if planner is not None:
        wrapper += "\n" + kernel_sources() + plan_source
    source = out / "timescale_online.c"
    text = checked_text("/* generated by timescale export-c */\n" + code + wrapper)
    write_all(out, {"timescale_online.h": header.encode(), source.name: text})
    return {"source": str(source), "header": str(out / "timescale_online.h"),
            "parameters": int(p.size), "work_doubles": int(fn.sz_w()),
            "estimates": None if estimator is None else list(estimator.params.names),
            "replanner": planner is not None}


def _describe(cfg: LoopConfig, estimating: bool = False) -> str:
    lp = cfg.loop
    model = "" if cfg.model_parameters is None else ", the model as data (ts_set_model)"
    if estimating:
        model += " and Algorithm 3's estimator"
    over = "alg3: Algorithm 3 over " if estimating else ""
    return (f"{over}{lp.kind} (alpha {lp.alpha:g}, beta {lp.beta:g}, k {lp.k:g}, "
            f"a {lp.a:g}, conflict {lp.conflict}){model}")
