/* The maximum velocity curve (core.h: ts_mvc), hand-written.

   With z = s', every row with |A| > eps bounds s'' by a quadratic in z: the upper bound
   of row r is pu_r + q_r z + w_r z^2 and the lower bound pl_r + q_r z + w_r z^2
   (q = -C / A, w = -B / A; pu, pl from hi - D and lo - D, swapped where A < 0).  From a
   point that is feasible at rest, the interval [max lower, min upper] first closes
   where the upper bound of one row meets the lower bound of another: the MVC is the
   smallest positive root over those pairs, over the rows that bound s' alone
   (lo <= B z^2 + C z + D <= hi, a zero-inertia row), and the caps.  Only the rows
   that move s'' enter the pairs, and a pair whose difference has no sign change for
   z > 0 (all three coefficients >= 0) is skipped without a square root. */
#include <math.h>

#include "core.h"

/* smallest root z > 0 of a z^2 + b z + c (INFINITY where none), by the numerically
   stable pair of roots */
static double mvc_root(double a, double b, double c) {
  double disc = b * b - 4 * a * c, sq, qq, r1, r2, best = INFINITY;
  if (!(disc >= 0)) return INFINITY;
  sq = sqrt(disc);
  qq = -0.5 * (b + (b >= 0 ? sq : -sq));
  r1 = a != 0 ? qq / a : (b != 0 ? -c / b : INFINITY);
  r2 = qq != 0 ? c / qq : INFINITY;
  if (r1 > 0 && r1 < best) best = r1;
  if (r2 > 0 && r2 < best) best = r2;
  return best;
}

static double mvc_point(const double *A, const double *B, const double *C, const double *D,
                        const double *lo, const double *hi, const double *eps, ts_int R,
                        double x_velocity, double x_cap, double round_off) {
  double umax = INFINITY, umin = -INFINITY, z = INFINITY, cap;
  ts_int r, k;
  int ok = x_velocity >= 0;
  /* feasible at rest: the s'' interval non-empty, the rows that bound s' alone hold */
  for (r = 0; r < R && ok; ++r) {
    int pos = A[r] > eps[r], neg = A[r] < -eps[r];
    double up = hi[r] - D[r], dn = lo[r] - D[r], slack = round_off * fabs(hi[r]);
    if (pos) {
      if (up / A[r] < umax) umax = up / A[r];
      if (dn / A[r] > umin) umin = dn / A[r];
    } else if (neg) {
      if (dn / A[r] < umax) umax = dn / A[r];
      if (up / A[r] > umin) umin = up / A[r];
    } else {
      ok = dn <= slack && up >= -slack;
    }
  }
  if (!ok || !(umin <= umax + round_off * (1 + fabs(umin) + fabs(umax)))) return -1.0;
  {
    /* the moving rows' bounds as quadratics in z (m of them), once per point */
    double w[R > 0 ? R : 1], q[R > 0 ? R : 1], pu[R > 0 ? R : 1], pl[R > 0 ? R : 1];
    ts_int m = 0;
    for (r = 0; r < R; ++r) {
      int pos = A[r] > eps[r], neg = A[r] < -eps[r];
      if (pos || neg) {
        w[m] = -B[r] / A[r];
        q[m] = -C[r] / A[r];
        pu[m] = ((pos ? hi[r] : lo[r]) - D[r]) / A[r];
        pl[m] = ((pos ? lo[r] : hi[r]) - D[r]) / A[r];
        ++m;
      } else {
        double r1 = mvc_root(-B[r], -C[r], hi[r] - D[r]);
        double r2 = mvc_root(B[r], C[r], D[r] - lo[r]);
        if (r1 < z) z = r1;
        if (r2 < z) z = r2;
      }
    }
    for (r = 0; r < m; ++r)
      for (k = 0; k < m; ++k) {
        double ca = w[r] - w[k], cb = q[r] - q[k], cc = pu[r] - pl[k], root;
        if (k == r || (ca >= 0 && cb >= 0 && cc >= 0)) continue;
        root = mvc_root(ca, cb, cc);
        if (root < z) z = root;
      }
  }
  cap = sqrt(x_cap);
  if (z > cap) z = cap;
  z = z * z;
  return z < x_velocity ? z : x_velocity;
}

void ts_mvc(const ts_rows *rows, double x_cap, double round_off, double *x_mvc) {
  ts_int R = rows->R, p;
  for (p = 0; p < rows->N; ++p) {
    ts_int o = p * R;
    x_mvc[p] = mvc_point(rows->A + o, rows->B + o, rows->C + o, rows->D + o, rows->lo,
                         rows->hi, rows->eps, R, rows->x_velocity[p], x_cap, round_off);
  }
}
