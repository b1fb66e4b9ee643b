/* Algorithm 3's re-planner in C (timescale.planning.replanner.Replanner.profile and the
   phase-plane solve it runs, timescale.planning.phase_plane._solve with clamp_start):
   the minimum-time profile of the controller's model (as ts_set_model last set it) from
   the reference's (s, s') to the end, on the plan's own grid from s on, at TR_HEADROOM x
   the torque limits - the rows from the generated ts_replan_rows, the maximum velocity
   curve of mvc_kernel.c, the sweeps of sweep_kernel.c, the cells of assemble_kernel.c
   (the planner core, core.h), the crossing nodes inserted as the Python assembly does.

   Compiled after the step, the estimator and the core's sources, with these defined by the
   export: TR_R (rows), TR_NODES (the plan's grid nodes, tr_nodes), TR_VEL (speed columns:
   joints with a velocity limit), tr_lo, tr_hi, tr_eps (TR_R), tr_vmax2 (TR_VEL, the
   limits squared), tr_vel_joint (TR_VEL), TR_MIN_CELL, TR_X_END (the end speed squared),
   TR_END_FREE_OK, the tolerances TR_*.  Static work arrays: no allocation. */

#define TR_MAXN (TR_NODES + 1)
#define TR_MAXC (2 * TR_MAXN)

static double tr_S[TR_MAXN], tr_pts[2 * TR_MAXN];
static double tr_pA[2 * TR_MAXN * TR_R], tr_pB[2 * TR_MAXN * TR_R], tr_pC[2 * TR_MAXN * TR_R],
    tr_pD[2 * TR_MAXN * TR_R], tr_pxv[2 * TR_MAXN], tr_pxvs[2 * TR_MAXN];
static double tr_A[TR_MAXN * TR_R], tr_B[TR_MAXN * TR_R], tr_C[TR_MAXN * TR_R],
    tr_D[TR_MAXN * TR_R], tr_xv[TR_MAXN], tr_xvs[TR_MAXN];
static double tr_coef[TR_MAXN * 12 * TR_R], tr_h[TR_MAXN], tr_cap[TR_MAXN];
static double tr_mvc[TR_MAXN], tr_K[TR_MAXN], tr_Kf[TR_MAXN], tr_x[TR_MAXN],
    tr_xfree[TR_MAXN], tr_stiff[TR_MAXN], tr_tmp[3 * TR_MAXN];
static double tr_node[9 * TR_MAXN], tr_cell[10 * TR_MAXN];
static const casadi_real *tr_arg[TR_SZ_ARG];
static casadi_real *tr_res[TR_SZ_RES];
static casadi_int tr_iw[TR_SZ_IW];
static casadi_real tr_w[TR_SZ_W];

/* the rows at one s (ConstraintRows.rows_from_sample): A, B, C, D (TR_R each) and the
   speed bound x_velocity and its slope (a re-plan backs nothing off: the bound is the
   limits' own, ConstraintRows.x_velocity_free, too) */
static int tr_rows(double s, double* A, double* B, double* C, double* D, double* xv,
                   double* xvs) {
  double g[TR_VEL + 1], dg[TR_VEL + 1], best = INFINITY, slope = 0.0;
  int j, first = 1;
  tr_arg[0] = &s;
  tr_arg[1] = TS_P;
  tr_res[0] = A; tr_res[1] = B; tr_res[2] = C; tr_res[3] = D; tr_res[4] = g; tr_res[5] = dg;
  if (ts_replan_rows(tr_arg, tr_res, tr_iw, tr_w, 0)) return -1;
  for (j = 0; j < TR_VEL; ++j) {   /* x <= v^2 / g, its slope -v^2 dg / g^2; the lowest */
    double x = g[j] > 0 ? tr_vmax2[j] / g[j] : INFINITY;
    double sl = g[j] > 0 ? -tr_vmax2[j] * dg[j] / (g[j] * g[j]) : 0.0;
    if (first || x < best) { best = x; slope = sl; }
    first = 0;
  }
  *xv = best;
  *xvs = isfinite(best) ? slope : 0.0;
  return 0;
}

/* the MVC at node k (mvc_kernel.c) */
static double tr_mvc_at(ts_int k) {
  double out;
  ts_rows rows = {1, TR_R, tr_A + k * TR_R, tr_B + k * TR_R, tr_C + k * TR_R,
                  tr_D + k * TR_R, tr_lo, tr_hi, tr_eps, &tr_xv[k]};
  ts_mvc(&rows, TR_MVC_X_CAP, TR_ROUND_OFF, &out);
  return out;
}

/* the sweep's coefficients of cell k (A, B, C, D at its start a, middle m, end b) */
static void tr_coef_of(double* out, ts_int a, ts_int m, ts_int b) {
  const double* src[4] = {tr_pA, tr_pB, tr_pC, tr_pD};
  ts_int idx[3] = {a, m, b}, p, q, r;
  for (p = 0; p < 3; ++p)
    for (q = 0; q < 4; ++q)
      for (r = 0; r < TR_R; ++r) out[p * 4 * TR_R + q * TR_R + r] = src[q][idx[p] * TR_R + r];
}

static int tr_free_end(ts_int k) {
  ts_int r;
  for (r = 0; r < TR_R; ++r)
    if (!(fabs(tr_A[k * TR_R + r]) <= tr_eps[r])) return 0;
  return 1;
}

/* The profile from (s, s') to sf: cells and their s (cells + 1), xa, xb, da, db (cells),
   at most TS_PROFILE_CAPACITY cells.  Returns 0, 1 (within 3 cells of the end: nothing
   to re-plan), -1 (no motion is possible from here for the model), -2 (bad state or no
   room). */
int ts_replan_profile(const ts_state* state, int* cells, double* s_out, double* xa_out,
                      double* xb_out, double* da_out, double* db_out) {
  double s = state->s, sd = state->sdot, x_start, x_end, xmax, top;
  ts_int N = 0, k, r, P, Nc, c;
  int free1;
  if (!isfinite(s) || !isfinite(sd)) return -2;
  if (s < TS_S0 - 1e-12 * (1.0 + fabs(TS_S0)) || s > TS_SF) return s > TS_SF ? 1 : -2;
  tr_S[N++] = s;
  for (k = 0; k < TR_NODES; ++k)
    if (tr_nodes[k] > s + TR_MIN_CELL) tr_S[N++] = tr_nodes[k];
  if (N - 1 < 3) return 1;
  /* rows at the nodes and cell middles (SubGrid.build(S, 2)) */
  P = 2 * (N - 1) + 1;
  for (k = 0; k < N - 1; ++k) {
    tr_pts[2 * k] = tr_S[k] + 0.0 * (tr_S[k + 1] - tr_S[k]);
    tr_pts[2 * k + 1] = tr_S[k] + 0.5 * (tr_S[k + 1] - tr_S[k]);
  }
  tr_pts[P - 1] = tr_S[N - 1];
  for (k = 0; k < P; ++k)
    if (tr_rows(tr_pts[k], tr_pA + k * TR_R, tr_pB + k * TR_R, tr_pC + k * TR_R,
                tr_pD + k * TR_R, &tr_pxv[k], &tr_pxvs[k]))
      return -2;
  for (k = 0; k < N; ++k) {
    for (r = 0; r < TR_R; ++r) {
      tr_A[k * TR_R + r] = tr_pA[2 * k * TR_R + r]; tr_B[k * TR_R + r] = tr_pB[2 * k * TR_R + r];
      tr_C[k * TR_R + r] = tr_pC[2 * k * TR_R + r]; tr_D[k * TR_R + r] = tr_pD[2 * k * TR_R + r];
    }
    tr_xv[k] = tr_pxv[2 * k]; tr_xvs[k] = tr_pxvs[2 * k];
  }
  /* the MVC, and what makes the path impassable (_solve's checks) */
  xmax = -INFINITY;
  for (k = 0; k < N; ++k) {
    tr_mvc[k] = tr_mvc_at(k);
    if (tr_mvc[k] < 0) return -1;
    if (tr_mvc[k] > xmax) xmax = tr_mvc[k];
  }
  top = TR_MVC_ZERO * (xmax > 1.0 ? xmax : 1.0);
  for (k = 1; k + 1 < N; ++k)
    if (tr_mvc[k] <= top) return -1;
  free1 = tr_free_end(N - 1) || TR_X_END < 0;          /* f'(sf) = 0, or asked free */
  x_start = sd > 0 ? sd * sd : 0.0;
  x_end = free1 ? tr_mvc[N - 1] : TR_X_END;
  if (x_start > tr_mvc[0]) x_start = tr_mvc[0];            /* clamp_start */
  if (x_end > tr_mvc[N - 1] * (1 + TR_ROUND_OFF)) return -1;
  /* (a free start end changes nothing: the start is clamped to what the model allows) */
  for (k = 0; k < N - 1; ++k) tr_h[k] = tr_S[k + 1] - tr_S[k];
  /* backward sweep: cells reversed, from the end */
  for (k = 0; k < N - 1; ++k) {
    ts_int cell = N - 2 - k;
    tr_coef_of(tr_coef + k * 12 * TR_R, 2 * (cell + 1), 2 * cell + 1, 2 * cell);
    tr_tmp[k] = -tr_h[cell];
    tr_cap[k] = tr_mvc[cell];
  }
  ts_sweep(N - 1, TR_R, 0, x_end, tr_coef, tr_lo, tr_hi, tr_eps, tr_tmp, tr_cap, TR_STIFF_STEP,
           TR_SOLVE_STEPS, tr_tmp + TR_MAXN, tr_tmp + 2 * TR_MAXN, tr_stiff);
  for (k = 0; k < N - 1; ++k) {
    tr_K[N - 2 - k] = tr_tmp[TR_MAXN + k];
    tr_Kf[N - 2 - k] = tr_tmp[2 * TR_MAXN + k];
    tr_cell[k] = tr_stiff[k];          /* the backward stiff flags, reversed below */
  }
  tr_K[N - 1] = x_end;
  tr_Kf[N - 1] = x_end;
  if (x_start > tr_K[0]) x_start = tr_K[0];                 /* clamp_start */
  /* forward sweep */
  for (k = 0; k < N - 1; ++k) {
    tr_coef_of(tr_coef + k * 12 * TR_R, 2 * k, 2 * k + 1, 2 * (k + 1));
    tr_cap[k] = tr_K[k + 1];
  }
  ts_sweep(N - 1, TR_R, 1, x_start, tr_coef, tr_lo, tr_hi, tr_eps, tr_h, tr_cap, TR_STIFF_STEP,
           TR_SOLVE_STEPS, tr_x + 1, tr_xfree, tr_stiff);
  tr_x[0] = x_start;
  if (!free1 && tr_x[N - 1] < x_end * (1 - TR_ON_CURVE)) return -1;
  /* comes to rest inside the path: no plan (_check_no_standstill) */
  xmax = -INFINITY;
  for (k = 0; k < N; ++k) if (tr_x[k] > xmax) xmax = tr_x[k];
  for (k = 1; k + 1 < N; ++k)
    if (tr_x[k] <= TR_ROUND_OFF * (xmax > 1e-300 ? xmax : 1e-300)) return -1;
  for (k = 0; k < N - 1; ++k)
    tr_stiff[k] = (tr_stiff[k] != 0.0 || tr_cell[N - 2 - k] != 0.0) ? 1.0 : 0.0;
  /* the cells (assemble_kernel.c), then the crossing nodes inserted (assembly.assemble) */
  Nc = N - 1;
  {
    double consts[5] = {1 - TR_MVC_TOUCH, 1 + TR_ROUND_OFF, TR_ON_CURVE, 1 - TR_ON_CURVE,
                        TR_STIFF_STEP};
    double *nd = tr_node, *cl = tr_cell;
    ts_assemble(N, TR_R, TR_CROSSING_STEPS, tr_S, tr_x, tr_xfree, tr_K, tr_Kf, tr_mvc,
                tr_stiff, tr_A, tr_B, tr_C, tr_D, tr_lo, tr_hi, tr_eps, tr_xv, tr_xv, tr_xvs,
                consts, nd, nd + TR_MAXN, nd + 2 * TR_MAXN, nd + 3 * TR_MAXN,
                nd + 4 * TR_MAXN, nd + 5 * TR_MAXN, nd + 6 * TR_MAXN, nd + 7 * TR_MAXN,
                nd + 8 * TR_MAXN, cl, cl + TR_MAXN, cl + 2 * TR_MAXN, cl + 3 * TR_MAXN,
                cl + 4 * TR_MAXN, cl + 5 * TR_MAXN, cl + 6 * TR_MAXN, cl + 7 * TR_MAXN,
                cl + 8 * TR_MAXN, cl + 9 * TR_MAXN);
  }
  {
    const double *touch = tr_node + 2 * TR_MAXN, *da = tr_cell, *db = tr_cell + TR_MAXN,
                 *ca_ = tr_cell + 2 * TR_MAXN, *cb_ = tr_cell + 3 * TR_MAXN,
                 *kind = tr_cell + 4 * TR_MAXN, *tau = tr_cell + 6 * TR_MAXN,
                 *xc = tr_cell + 7 * TR_MAXN, *slf = tr_cell + 8 * TR_MAXN,
                 *slb = tr_cell + 9 * TR_MAXN;
    ts_int out = 0;
    for (c = 0; c < Nc; ++c) {
      int base = ((int)kind[c]) & 7, cross = base == 2 || base == 4 || base == 5;
      double t = tau[c], h = tr_S[c + 1] - tr_S[c];
      int inside = cross && !(t <= TR_ON_CURVE) && !(t >= 1 - TR_ON_CURVE);
      if (out + 2 > TS_PROFILE_CAPACITY) return -2;
      if (!inside) {
        s_out[out] = tr_S[c];
        xa_out[out] = tr_x[c]; xb_out[out] = tr_x[c + 1];
        da_out[out] = da[c]; db_out[out] = db[c];
        /* the chord where a node's slope is not to be trusted */
        {
          double chord = (tr_x[c + 1] - tr_x[c]) / (tr_S[c + 1] - tr_S[c]);
          if (ca_[c] != 0.0 || !isfinite(da_out[out])) da_out[out] = chord;
          if (cb_[c] != 0.0 || !isfinite(db_out[out])) db_out[out] = chord;
        }
        ++out;
      } else {
        double sc = tr_S[c] + t * h, x = xc[c], sf = slf[c], sb = slb[c];
        double A[TR_R], B[TR_R], C[TR_R], D[TR_R], xv, xvs, lower, upper, chord;
        if (tr_rows(sc, A, B, C, D, &xv, &xvs)) return -2;
        bounds(TR_R, A, B, C, D, tr_lo, tr_hi, tr_eps, x, &lower, &upper);
        if (!(touch[c] != 0.0 || !isfinite(upper))) sf = 2 * upper;
        if (!(touch[c + 1] != 0.0 || !isfinite(lower))) sb = 2 * lower;
        /* [s_c, sc]: the first arc; [sc, s_c+1]: the second */
        s_out[out] = tr_S[c];
        xa_out[out] = tr_x[c]; xb_out[out] = x;
        da_out[out] = da[c]; db_out[out] = sf;
        chord = (x - tr_x[c]) / (sc - tr_S[c]);
        if (ca_[c] != 0.0 || !isfinite(da_out[out])) da_out[out] = chord;
        if (!isfinite(db_out[out])) db_out[out] = chord;
        ++out;
        s_out[out] = sc;
        xa_out[out] = x; xb_out[out] = tr_x[c + 1];
        da_out[out] = sb; db_out[out] = db[c];
        chord = (tr_x[c + 1] - x) / (tr_S[c + 1] - sc);
        if (!isfinite(da_out[out])) da_out[out] = chord;
        if (cb_[c] != 0.0 || !isfinite(db_out[out])) db_out[out] = chord;
        ++out;
      }
    }
    s_out[out] = tr_S[N - 1];
    for (c = 0; c < out; ++c)   /* a model whose numbers overflow gives no profile */
      if (!isfinite(xa_out[c]) || !isfinite(xb_out[c]) || !isfinite(da_out[c])
          || !isfinite(db_out[c]) || !isfinite(s_out[c]))
        return -1;
    *cells = (int)out;
  }
  return 0;
}

int ts_replan(ts_state* state) {
  static double s[TS_PROFILE_CAPACITY + 1], xa[TS_PROFILE_CAPACITY], xb[TS_PROFILE_CAPACITY],
      da[TS_PROFILE_CAPACITY], db[TS_PROFILE_CAPACITY];
  int cells = 0, status = ts_replan_profile(state, &cells, s, xa, xb, da, db);
  if (status != 0) return status;
  if (ts_set_profile(state, cells, s, xa, xb, da, db) != 0) return -2;
  state->xf = 0.0;   /* Algorithm 2's filter restarts on the new profile */
  return 0;
}
