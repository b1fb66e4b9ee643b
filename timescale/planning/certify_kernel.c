/* The certification of a profile's cubic cells (core.h: ts_certify, called by
   timescale.planning.admissibility).

   For each group of P samples (sample i reads the rows at row_of[i]) (a grid cell's
   sub-points, or a cell's extra points): the cubic x(s) and s'' = (1/2) dx/ds at each
   sample, every row's ratio (A s'' + B x + C sqrt(x) + D) / (hi or lo), every joint's
   velocity ratio sqrt(x / x_velocity_j); a column whose group can reach 1 between
   samples is raised to the peak of the parabola through each sample and its neighbours;
   then, per profile cell, the largest excess over 1 per row and of the velocity, and the
   largest ratio with its sample (the first one, in sample order) and row.  A NaN
   propagates through the maxima as numpy's would. */
#include <math.h>
#include <stdlib.h>

#include "core.h"

static void hermite(double xa, double xb, double da, double db, double h, double tau,
                    double* value, double* slope) {
  double t2 = tau * tau, t3 = tau * tau * tau;
  *value = ((2 * t3 - 3 * t2 + 1) * xa + (t3 - 2 * t2 + tau) * h * da
            + (-2 * t3 + 3 * t2) * xb + (t3 - t2) * h * db);
  *slope = ((6 * t2 - 6 * tau) * xa + (3 * t2 - 4 * tau + 1) * h * da
            + (-6 * t2 + 6 * tau) * xb + (3 * t2 - 2 * tau) * h * db) / h;
}

static double np_max(double a, double b) { return (a != a || a >= b) ? a : (b != b ? b : b); }

/* column c of a group (P values v, positions tau, cells k): the parabola peaks */
static void peaks(ts_int P, const double* v, ts_int stride, const double* tau,
                  const ts_int* k, double* out) {
  out[0] = v[0];
  out[(P - 1)] = v[(P - 1) * stride];
  for (ts_int p = 1; p < P - 1; ++p) {
    double a = v[(p - 1) * stride], b = v[p * stride], c = v[(p + 1) * stride];
    double inner = b;
    if (k[p - 1] == k[p] && k[p] == k[p + 1]) {
      double d1 = tau[p] - tau[p - 1], d2 = tau[p + 1] - tau[p];
      double s1 = (b - a) / d1, s2 = (c - b) / d2;
      double curv = (s2 - s1) / (d1 + d2);
      double slope = s2 - curv * d2;
      double at = -slope / (2 * curv);
      if (at < -d1) at = -d1;           /* np.clip: NaN stays NaN */
      if (at > d2) at = d2;
      double top = b + slope * at + curv * at * at;
      if (curv < 0 && isfinite(top)) inner = top;
    }
    out[p] = np_max(b, inner);
  }
}

/* Returns 0, or -1 when out of memory.  Accumulates into the per-cell outputs. */
int ts_certify(ts_int groups, ts_int P, ts_int R, ts_int J, double bound,
               const ts_int* k, const double* tau, const double* s, const ts_int* row_of,
               const double* xa, const double* xb, const double* da, const double* db,
               const double* h,
               const double* A, const double* B, const double* C, const double* D,
               const double* lo, const double* hi, const double* xv,
               double* excess, double* vexcess, double* top, double* top_s,
               ts_int* top_row, double* vtop, double* vtop_s) {
  ts_int W = R + J;
  double* val = (double*)malloc(sizeof(double) * (size_t)(P * W));
  double* col = (double*)malloc(sizeof(double) * (size_t)P);
  if (!val || !col) { free(val); free(col); return -1; }
  for (ts_int g = 0; g < groups; ++g) {
    ts_int i0 = g * P;
    for (ts_int p = 0; p < P; ++p) {
      ts_int i = i0 + p, c = k[i];
      double x, dx;
      hermite(xa[c], xb[c], da[c], db[c], h[c], tau[i], &x, &dx);
      double sd = 0.5 * dx;
      double xp = np_max(x, 0.0), sq = sqrt(xp);
      ts_int q = row_of[i];
      for (ts_int r = 0; r < R; ++r) {
        ts_int ir = q * R + r;
        double v = A[ir] * sd + B[ir] * xp + C[ir] * sq + D[ir];
        val[p * W + r] = v >= 0 ? v / hi[r] : v / lo[r];
      }
      for (ts_int j = 0; j < J; ++j) val[p * W + R + j] = sqrt(xp / xv[q * J + j]);
    }
    for (ts_int w = 0; w < W; ++w) {
      double mx = val[w], mn = val[w];
      for (ts_int p = 1; p < P; ++p) {
        double v = val[p * W + w];
        mx = np_max(mx, v);
        mn = (mn != mn || mn <= v) ? mn : v;
      }
      if (mx + bound * (mx - mn) > 1.0) {
        peaks(P, val + w, W, tau + i0, k + i0, col);
        for (ts_int p = 0; p < P; ++p) val[p * W + w] = np_max(val[p * W + w], col[p]);
      }
    }
    for (ts_int p = 0; p < P; ++p) {
      ts_int i = i0 + p, c = k[i];
      const double* v = val + p * W;
      ts_int best = 0;
      for (ts_int r = 0; r < R; ++r) {
        double e = np_max(v[r] - 1.0, 0.0);
        excess[c * R + r] = np_max(excess[c * R + r], e);
        if (v[r] > v[best] || (v[r] != v[r] && v[best] == v[best])) best = r;  /* argmax */
      }
      /* a NaN is kept, as numpy's maximum keeps it (and then never located) */
      if (v[best] > top[c] || (v[best] != v[best] && top[c] == top[c])) {
        top[c] = v[best]; top_s[c] = s[i]; top_row[c] = best;
      }
      double vel = v[R];
      for (ts_int j = 1; j < J; ++j) vel = np_max(vel, v[R + j]);
      vexcess[c] = np_max(vexcess[c], np_max(vel - 1.0, 0.0));
      if (vel > vtop[c] || (vel != vel && vtop[c] == vtop[c])) { vtop[c] = vel; vtop_s[c] = s[i]; }
    }
  }
  free(val); free(col);
  return 0;
}
