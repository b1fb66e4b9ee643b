"""Algorithm 3's estimator as C99, beside the exported step (``export-c --algorithm alg3``).

:func:`estimator_c` writes the on-line estimator of :class:`~timescale.online.estimation.
RecursiveEstimator` for a controller to run sample by sample next to ``ts_step``:

* the regression rows ``z = H phi`` of one sample - the inverse dynamics' regressor
  (:func:`~timescale.robot.regressor.regressor_sx`) times the error model's maps, with the
  nominal parameters and friction folded in - as CasADi's code generation;
* the per-sample loop of ``rls_kernel.c`` itself (both low-passes, the torque-step
  hold-off, the RLS step), compiled in with ``TS_RLS_EXPORT`` (no allocation);
* the estimate made a rigid body and a model for ``ts_set_model``
  (:meth:`~timescale.online.error_model.ParameterMap.physical`, then
  :func:`~timescale.robot.regressor.inertial_parameters` and the friction).

It keeps :meth:`RecursiveEstimator.feed`'s timing: sample ``k`` is processed when sample
``k + 1`` arrives (its ``q''`` is the central difference of the measured ``q'``), so the
estimate lags by one sample.  The filters are sized for the ``dt`` it was exported with.
``tests/test_export_estimator.py`` holds it to the numpy estimator (1e-10 of each
entry's box) over a run, and the model to the numpy conversion.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..online.estimation import RecursiveEstimator
from ..robot.regressor import dynamic_parameters, regressor_sx

#: the estimate's mass at or below which a payload is no payload (ParameterMap.physical)
_NO_MASS = 1e-9

ESTIMATOR_API = """
/* Algorithm 3's estimator (exported with --algorithm alg3): the model error phi from the
 * measured motion and the torque applied, by recursive least squares.  It assumes one
 * sample every {dt!r} s (its filters and hold-off are sized for it: export again with
 * --dt for another rate; ts_step's own dt may vary).  phi = 0 is the nominal model; its
 * entries, with their box (ts_estimate_model clips to it):
{table}
 * scale_<joint>: the link's mass, first moment and inertia times (1 + phi) (the last
 * link has none when a payload is estimated: the payload stands in for it);
 * payload_*: a body added to the last link, as dynamic parameters about that joint's
 * frame origin (Pinocchio's order: m, m c, then ixx, ixy, iyy, ixz, iyz, izz - not the
 * model's xx, xy, xz, yy, yz, zz about the centre of mass);
 * friction_<joint>: viscous friction added to the model's. */
#define TS_ESTIMATES {m}
/* Start again: phi = 0 (the nominal model), its prior covariance, the filters empty. */
void ts_estimator_init(void);
/* One sample: measured q, q' and the torque applied over it (TS_N each, the command
 * clipped to the actuators' limits).  The sample before it is processed (the estimate
 * lags by one sample).  Returns 1 if the estimate was updated, 0 if not (too little
 * excitation, a torque step's hold-off, the first sample), -1 for a NaN or infinite
 * value (nothing changes), -2 if the covariance lost its definiteness. */
int ts_estimator_feed(const double *q, const double *qd, const double *tau);
/* The estimate phi (TS_ESTIMATES doubles), as the filter holds it. */
void ts_estimate(double *phi);
/* The model of an estimate phi, for ts_set_model: phi in its box, the payload made a
 * rigid body within {radius!r} m of the last joint's frame, then per link the mass,
 * centre of mass and inertia, and the friction (TS_MODEL_PARAMETERS doubles).
 * Returns 0, or -1 if phi holds a NaN or a link's mass is not > 0 (model unchanged). */
int ts_estimate_model(const double *phi, double *model);
"""

_ESTIMATOR_C = """
/* ---- Algorithm 3's estimator: the rows above, rls_kernel.c's loop, the model ---- */
#define TE_N {n}
#define TE_M {m}
static const double te_filter[5] = {{{filter}}};
static const double te_Q[TE_M * TE_M] = {{{Q}}};
static const double te_w[TE_M] = {{{w}}};
static const double te_p0[TE_M] = {{{p0}}};                  /* the prior's variances */
static const double te_lower[TE_M] = {{{lower}}};
static const double te_upper[TE_M] = {{{upper}}};
static const double te_consts[3] = {{{consts}}};
static const double te_jump_level[TE_N] = {{{jump_level}}};
static const double te_pi0[10 * TE_N] = {{{pi0}}};
static const double te_bpi[10 * TE_N * TE_M] = {{{bpi}}};   /* row-major (10 n, m) */
static const double te_d0[TE_N] = {{{d0}}};
static const double te_bd[TE_N * TE_M] = {{{bd}}};          /* row-major (n, m) */
static const double te_dt = {dt!r}, te_radius = {radius!r};
static const ts_int te_hold = {hold};
static const int te_payload = {payload}, te_held = {held};   /* payload_m's index or -1 */

static double te_phi[TE_M], te_P[TE_M * TE_M], te_noise[TE_N], te_fh[4 * TE_N * TE_M],
    te_fz[4 * TE_N], te_started[2], te_quiet, te_largest, te_updates;
static double te_q[2][TE_N], te_v[2][TE_N], te_t[2][TE_N];   /* the two samples held */
static long te_seen = -1;                                     /* -1: not started */
static double te_h[TE_N * TE_M], te_z[TE_N], te_hf[TE_N * TE_M], te_zf[TE_N],
    te_work[TS_RLS_WORK(TE_N, TE_M)];
static const casadi_real *te_arg[{sz_arg}];
static casadi_real *te_res[{sz_res}];
static casadi_int te_iw[{sz_iw}];
static casadi_real te_rw[{sz_w}];

void ts_estimator_init(void) {{
  int i;
  for (i = 0; i < TE_M; ++i) te_phi[i] = 0.0;
  for (i = 0; i < TE_M * TE_M; ++i) te_P[i] = i % (TE_M + 1) ? 0.0 : te_p0[i / TE_M];
  for (i = 0; i < TE_N; ++i) te_noise[i] = te_consts[2];
  te_started[0] = te_started[1] = 0.0;
  te_quiet = te_largest = te_updates = 0.0;
  te_seen = 0;
}}

int ts_estimator_feed(const double *q, const double *qd, const double *tau) {{
  double a[TE_N], torque[TE_N], jump = 0.0, span;
  const double *vb, *tb;
  int i, flag;
  for (i = 0; i < TE_N; ++i)
    if (!isfinite(q[i]) || !isfinite(qd[i]) || !isfinite(tau[i])) return -1;
  if (te_seen < 0) ts_estimator_init();
  flag = 0;
  if (te_seen > 0) {{   /* the held sample k (slot 1), its predecessor (slot 0) if any */
    vb = te_seen > 1 ? te_v[0] : te_v[1];
    tb = te_seen > 1 ? te_t[0] : te_t[1];
    span = te_seen > 1 ? 2.0 : 1.0;
    if (te_seen == 1) jump = 1.0;
    for (i = 0; i < TE_N; ++i) {{
      a[i] = (qd[i] - vb[i]) / (span * te_dt);
      if (te_seen > 1 && fabs(te_t[1][i] - te_t[0][i]) > te_jump_level[i]) jump = 1.0;
      torque[i] = te_held ? 0.5 * (tb[i] + te_t[1][i]) : te_t[1][i];
    }}
    te_arg[0] = te_q[1]; te_arg[1] = te_v[1]; te_arg[2] = a; te_arg[3] = torque;
    te_res[0] = te_h; te_res[1] = te_z;
    if (ts_estimator_rows(te_arg, te_res, te_iw, te_rw, 0)) return -2;
    flag = rls_sample(TE_N, TE_M, te_h, te_z, jump, te_filter, te_hold, te_fh, te_fz,
                      te_started, &te_quiet, te_phi, te_P, te_noise, &te_largest,
                      &te_updates, te_Q, te_w, te_lower, te_upper, te_consts, te_hf, te_zf,
                      te_work);
    if (flag < 0) flag = -2;
  }}
  for (i = 0; i < TE_N; ++i) {{
    te_q[0][i] = te_q[1][i]; te_v[0][i] = te_v[1][i]; te_t[0][i] = te_t[1][i];
    te_q[1][i] = q[i]; te_v[1][i] = qd[i]; te_t[1][i] = tau[i];
  }}
  ++te_seen;
  return flag;
}}

void ts_estimate(double *phi) {{
  int i;
  if (te_seen < 0) ts_estimator_init();
  for (i = 0; i < TE_M; ++i) phi[i] = te_phi[i];
}}

int ts_estimate_model(const double *phi_in, double *model) {{
  double phi[TE_M], pi[10 * TE_N];
  int i, j, k;
  for (i = 0; i < TE_M; ++i) {{
    if (!isfinite(phi_in[i])) return -1;
    phi[i] = phi_in[i] < te_lower[i] ? te_lower[i]
             : phi_in[i] > te_upper[i] ? te_upper[i] : phi_in[i];
  }}
  if (te_payload >= 0) {{   /* the payload a rigid body (ParameterMap.physical) */
    double *p = phi + te_payload, m = p[0];
    if (m <= {no_mass!r}) {{
      for (i = 1; i < 10; ++i) p[i] = 0.0;
    }} else {{
      double c[3], cc, far, J[9], A[9], d[3], V[9], shift[9], r2 = m * te_radius * te_radius;
      double lo = INFINITY, hi = -INFINITY;
      for (i = 0; i < 3; ++i) c[i] = p[1 + i] / m;
      far = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
      if (far > te_radius)
        for (i = 0; i < 3; ++i) {{ c[i] = c[i] * (te_radius / far); p[1 + i] = m * c[i]; }}
      cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
      /* about the joint frame: ixx, ixy, iyy, ixz, iyz, izz */
      J[0] = p[4]; J[1] = J[3] = p[5]; J[4] = p[6]; J[2] = J[6] = p[7]; J[5] = J[7] = p[8];
      J[8] = p[9];
      for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {{
          shift[3 * i + j] = m * ((i == j ? cc : 0.0) - c[i] * c[j]);
          A[3 * i + j] = J[3 * i + j] - shift[3 * i + j];
        }}
      jacobi(3, A, d, V);
      for (i = 0; i < 3; ++i) {{ if (d[i] < lo) lo = d[i]; if (d[i] > hi) hi = d[i]; }}
      if (!(lo >= 0.0 && hi <= r2)) {{
        double F[9];
        for (i = 0; i < 3; ++i) d[i] = d[i] < 0.0 ? 0.0 : d[i] > r2 ? r2 : d[i];
        for (i = 0; i < 3; ++i)
          for (j = 0; j < 3; ++j) {{
            double sum = 0.0;
            for (k = 0; k < 3; ++k) sum += V[3 * i + k] * d[k] * V[3 * j + k];
            F[3 * i + j] = sum + shift[3 * i + j];
          }}
        p[4] = F[0]; p[5] = F[1]; p[6] = F[4]; p[7] = F[2]; p[8] = F[5]; p[9] = F[8];
      }}
    }}
  }}
  for (i = 0; i < 10 * TE_N; ++i) {{
    double sum = te_pi0[i];
    for (j = 0; j < TE_M; ++j) sum += te_bpi[i * TE_M + j] * phi[j];
    pi[i] = sum;
  }}
  for (i = 0; i < TE_N; ++i) {{   /* per link: mass, centre of mass, inertia about it */
    const double *t = pi + 10 * i;
    double m = t[0], c[3], cc;
    if (!(m > 0.0)) return -1;
    for (j = 0; j < 3; ++j) c[j] = t[1 + j] / m;
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    model[10 * i] = m;
    for (j = 0; j < 3; ++j) model[10 * i + 1 + j] = c[j];
    model[10 * i + 4] = t[4] - m * (cc - c[0] * c[0]);
    model[10 * i + 5] = t[5] + m * (c[0] * c[1]);
    model[10 * i + 6] = t[7] + m * (c[0] * c[2]);
    model[10 * i + 7] = t[6] - m * (cc - c[1] * c[1]);
    model[10 * i + 8] = t[8] + m * (c[1] * c[2]);
    model[10 * i + 9] = t[9] - m * (cc - c[2] * c[2]);
  }}
  for (i = 0; i < TE_N; ++i) {{
    double sum = te_d0[i];
    for (j = 0; j < TE_M; ++j) sum += te_bd[i * TE_M + j] * phi[j];
    model[10 * TE_N + i] = sum;
  }}
  return 0;
}}
"""


def rows_function(est: RecursiveEstimator) -> ca.Function:
    """``(q, v, a, tau) -> (H^T (m, n), z (n,))``: :meth:`RecursiveEstimator.rows` of one
    sample as CasADi SX, the nominal parameters and the error model's maps as constants
    (``H^T`` column-major is ``H`` row-major, as ``rls_kernel.c`` reads it)."""
    pm = est.params
    tree, n = pm.robot.tree, pm.robot.n
    q, v, a, tau = (ca.SX.sym(k, n) for k in ("q", "v", "a", "tau"))
    y, tau_a = regressor_sx(tree, q, v, a)
    h = y @ ca.DM(pm.b_pi) + ca.diag(v) @ ca.DM(pm.b_d)
    z = tau - y @ ca.DM(dynamic_parameters(tree)) - tau_a - ca.DM(pm.robot.damping) * v
    return ca.Function("ts_estimator_rows", [q, v, a, tau], [h.T, z],
                       ["q", "v", "a", "tau"], ["Ht", "z"])


#: units of the estimate's entries, by name prefix
_UNITS = {"scale_": "1", "payload_m": "kg", "payload_mc": "kg m", "payload_i": "kg m^2",
          "friction_": "N m s/rad"}


def _table(pm) -> str:
    """One header comment line per entry of phi: index, name, unit, box."""
    joints = pm.robot.tree.joints
    lines = []
    for i, (name, lo, hi) in enumerate(zip(pm.names, pm.lower, pm.upper)):
        unit = next(u for p, u in sorted(_UNITS.items(), key=lambda kv: -len(kv[0]))
                    if name.startswith(p))
        joint = name.removeprefix("friction_")
        if name.startswith("friction_") and joints[pm.robot.joint_names.index(joint)].kind \
                == "prismatic":
            unit = "N s/m"
        lines.append(f" *   [{i:2d}] {name:<34} {unit:<10} [{lo:.6g}, {hi:.6g}]")
    return "\n".join(lines)


def _numbers(values) -> str:
    return ", ".join(repr(float(v)) for v in np.ravel(values))


def estimator_c(est: RecursiveEstimator, rows: ca.Function) -> tuple[str, str]:
    """``(header, source)`` of the estimator ``est`` (module doc); ``rows``
    (:func:`rows_function`) must already be in the same CasADi code generator, and the
    source goes after ``rls_kernel.c`` (compiled with ``TS_RLS_EXPORT``)."""
    pm = est.params
    c = est.kernel_constants()
    payload = pm.names.index("payload_m") if "payload_m" in pm.names else -1
    header = ESTIMATOR_API.format(table=_table(pm), dt=float(est.dt), m=pm.size,
                                  radius=float(pm.payload_radius))
    source = _ESTIMATOR_C.format(
        n=pm.robot.n, m=pm.size, filter=_numbers(c["filter"]), Q=_numbers(c["Q"]),
        w=_numbers(c["w"]), p0=_numbers(np.diag(est.P0)), lower=_numbers(c["lower"]),
        upper=_numbers(c["upper"]),
        consts=_numbers(c["consts"]),
        jump_level=_numbers(est.torque_jump * pm.robot.torque_limits),
        pi0=_numbers(dynamic_parameters(pm.robot.tree)), bpi=_numbers(pm.b_pi),
        d0=_numbers(pm.robot.damping), bd=_numbers(pm.b_d), dt=float(est.dt),
        radius=float(pm.payload_radius), hold=est.hold, payload=payload,
        held=int(est.held_torque), no_mass=_NO_MASS, sz_arg=rows.sz_arg(),
        sz_res=rows.sz_res(), sz_iw=max(rows.sz_iw(), 1), sz_w=max(rows.sz_w(), 1))
    return header, source


def rls_source() -> str:
    """``rls_kernel.c`` without its allocating batch entry point (``TS_RLS_EXPORT``)."""
    text = (Path(__file__).parents[1] / "online" / "rls_kernel.c").read_text()
    return "#define TS_RLS_EXPORT\n" + text
