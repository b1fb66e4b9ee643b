/* The phase-plane sweeps (core.h: ts_sweep): one RK4 step of dx/ds = 2 u_max (forward)
   or 2 u_min (backward) over a cell, with R constraint rows as data at the cell's start,
   middle and end, the explicit-Euler fallback where a stage leaves the admissible
   region, implicit Euler with Richardson extrapolation where the bound is stiff, the
   Euler step where the integrated one collapses, and the clamp to the cap.  A branch is
   evaluated only when taken.

   Rows with |A| <= eps bound s' only: they give -+1e300 in the bound. */
#include <math.h>

#include "core.h"

#define BIG 1e300

typedef struct {
  ts_int R;
  const double *lo, *hi, *eps;
  double stiff_step;
  ts_int solve_steps;
} rows_t;

/* u_max (upper) or u_min at x from one point's coefficients c4 = A, B, C, D (4 R);
   *slope: d(2 u)/dx of the active row (0 for a +-BIG entry) */
static double bound(const rows_t* r, const double* c4, double x, int upper, double* slope) {
  ts_int R = r->R, i, best = -1;
  double xv = x > 0 ? x : 0.0, sq = sqrt(xv), out = upper ? BIG : -BIG;
  const double *A = c4, *B = c4 + R, *C = c4 + 2 * R, *D = c4 + 3 * R;
  for (i = 0; i < R; ++i) {
    double rest = B[i] * xv + C[i] * sq + D[i], v;
    int pos = A[i] > r->eps[i], neg = A[i] < -r->eps[i];
    if (!pos && !neg) continue;
    if (upper) v = pos ? (r->hi[i] - rest) / A[i] : (r->lo[i] - rest) / A[i];
    else v = pos ? (r->lo[i] - rest) / A[i] : (r->hi[i] - rest) / A[i];
    if (upper ? v < out : v > out) { out = v; best = i; }
  }
  if (slope) {
    /* the derivative of the bound's formula, operation by operation: d fmax(x, 0) =
       [0 <= x] / ([0 <= x] + [x <= 0]) (1/2 at 0), d sqrt = that / (2 sqrt(fmax(x, 0))) -
       so at rest it is inf, times C (NaN where C = 0, which compares false) */
    double d1 = (double)(0 <= x) / ((double)(0 <= x) + (double)(x <= 0));
    double d2 = d1 / (2.0 * sq);
    *slope = best < 0 ? 0.0 : 2.0 * (-(B[best] * d1 + C[best] * d2) / A[best]);
  }
  return out;
}

/* some s'' satisfies every row at x (below the MVC) */
static int admissible(const rows_t* r, const double* c4, double x) {
  ts_int R = r->R, i;
  double xv = x > 0 ? x : 0.0, sq = sqrt(xv), lower, upper;
  const double *A = c4, *B = c4 + R, *C = c4 + 2 * R, *D = c4 + 3 * R;
  if (!(x >= 0)) return 0;
  for (i = 0; i < R; ++i) {
    int moving = A[i] > r->eps[i] || A[i] < -r->eps[i];
    double rest = B[i] * xv + C[i] * sq + D[i], slack = 1e-12 * fabs(r->hi[i]);
    if (!moving && !(r->lo[i] - rest <= slack && r->hi[i] - rest >= -slack)) return 0;
  }
  lower = bound(r, c4, x, 0, 0);
  upper = bound(r, c4, x, 1, 0);
  return lower <= upper + 1e-12 * (1 + fabs(lower) + fabs(upper));
}

/* implicit Euler y = x0 + step 2 u(y) for y in [0, top], by Illinois steps; *ok: the
   solution is admissible */
static double implicit(const rows_t* r, const double* c4, double x0, double step, double top,
                       int upper, int* ok) {
  double a = 0.0, b = top, ga, gb, side = 0.0, y;
  ts_int k;
  ga = a - x0 - step * 2 * bound(r, c4, a, upper, 0);
  gb = b - x0 - step * 2 * bound(r, c4, b, upper, 0);
  {
    double g0 = ga, gtop = gb;
    for (k = 0; k < r->solve_steps; ++k) {
      double m = (a * gb - b * ga) / (gb != ga ? gb - ga : 1.0), gm;
      int left;
      m = m > a ? m : a;
      m = m < b ? m : b;
      gm = m - x0 - step * 2 * bound(r, c4, m, upper, 0);
      left = (gm < 0) == (ga < 0);
      if (left && side < 0) gb = 0.5 * gb;
      if (!left && side > 0) ga = 0.5 * ga;
      if (left) { a = m; ga = gm; side = -1; } else { b = m; gb = gm; side = 1; }
    }
    y = fabs(ga) <= fabs(gb) ? a : b;
    if (g0 >= 0) y = 0.0;
    else if (gtop <= 0) y = top;
  }
  *ok = admissible(r, c4, y);
  return y;
}

/* one step from x over a cell of width h (negative: backward), coefficients coef (12 R:
   start, middle, end), cap; writes x_free and stiff, returns x_next */
static double step(const rows_t* r, const double* coef, double x, double h, double cap,
                   int upper, double* x_free, double* stiff_out) {
  ts_int R = r->R;
  const double *p0 = coef, *p1 = coef + 4 * R, *p2 = coef + 8 * R;
  double s0, s1, s2, k1, k2, k3, k4, rk, euler, free;
  int stiff;
  k1 = 2 * bound(r, p0, x, upper, &s0);
  k2 = 2 * bound(r, p1, x + 0.5 * h * k1, upper, &s1);
  k3 = 2 * bound(r, p1, x + 0.5 * h * k2, upper, 0);
  k4 = 2 * bound(r, p2, x + h * k3, upper, 0);
  bound(r, p2, x + h * k3, upper, &s2);
  if (admissible(r, p1, x + 0.5 * h * k1) && admissible(r, p1, x + 0.5 * h * k2)
      && admissible(r, p2, x + h * k3))
    rk = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
  else
    rk = x + h * k1;
  stiff = h * s0 < -r->stiff_step || h * s1 < -r->stiff_step || h * s2 < -r->stiff_step;
  euler = x + h * 2 * bound(r, upper ? p0 : p2, x, upper, 0);
  if (stiff) {
    double top = 2 * fmax(fmax(x, cap), 1e-300), full, half, halves;
    int ok_full, ok_half, ok_halves;
    full = implicit(r, p2, x, h, top, upper, &ok_full);
    half = implicit(r, p1, x, 0.5 * h, top, upper, &ok_half);
    halves = implicit(r, p2, half, 0.5 * h, top, upper, &ok_halves);
    if (ok_full && ok_half && ok_halves) {
      int agree = fabs(halves - full) <= 0.1 * fmax(halves, 1e-300);
      free = agree ? 2 * halves - full : halves;
    } else {
      free = full > 0 ? full : x + h * 2 * bound(r, p0, x, upper, 0);
    }
  } else {
    free = rk;
  }
  free = free > 0 ? free : 0.0;
  if (euler > 0 && euler <= 1e3 * fmax(cap, x) && free < 0.5 * euler) free = euler;
  *x_free = free;
  *stiff_out = stiff ? 1.0 : 0.0;
  return free < cap ? free : cap;
}

/* the sweep over N cells from x0 (core.h) */
void ts_sweep(ts_int N, ts_int R, int upper, double x0, const double* coef, const double* lo,
              const double* hi, const double* eps, const double* h, const double* cap,
              double stiff_step, ts_int solve_steps, double* x_next, double* x_free,
              double* stiff) {
  rows_t r = {R, lo, hi, eps, stiff_step, solve_steps};
  double x = x0;
  ts_int k;
  for (k = 0; k < N; ++k) {
    x = step(&r, coef + k * 12 * R, x, h[k], cap[k], upper, &x_free[k], &stiff[k]);
    x_next[k] = x;
  }
}
