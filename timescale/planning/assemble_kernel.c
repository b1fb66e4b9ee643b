/* The numeric core of the phase-plane planner's assembly (core.h: ts_assemble, called by
   timescale.planning.assembly.assemble): per node the bounds on s'' at the profile, the
   MVC's slope, which nodes touch the MVC or lose a row's s''; per cell its kind (forward
   arc, backward arc, crossing, slide along the MVC), its slopes at both ends and whether
   to use the chord; and, per crossing cell, where the two arcs meet (Illinois on the
   cubics' difference).  Reductions are max/min only; the MVC's slope uses
   numpy.gradient's formulas and its test for a uniform grid. */
#include <math.h>

#include "core.h"

/* the cell kinds (the strings of profile.info["cell_kind"] are built from them) */
enum { K_F = 0, K_B = 1, K_X = 2, K_S = 3, K_MX = 4, K_XM = 5, K_STIFF = 8, K_DEGEN = 16 };

/* lower / upper bound on s'' of node k's rows at s'^2 = x (ConstraintRows.sddot_bounds) */
static void bounds(ts_int R, const double* A, const double* B, const double* C,
                   const double* D, const double* lo, const double* hi, const double* eps,
                   double x, double* lower, double* upper) {
  double xx = x > 0.0 ? x : 0.0, sq, lmax = -INFINITY, umin = INFINITY;
  ts_int r;
  if (x != x) xx = x;   /* np.maximum propagates a NaN */
  sq = sqrt(xx);
  for (r = 0; r < R; ++r) {
    double rest = B[r] * xx + C[r] * sq + D[r], up = hi[r] - rest, dn = lo[r] - rest;
    int pos = A[r] > eps[r], neg = A[r] < -eps[r];
    double safe = (pos || neg) ? A[r] : 1.0, u, l;
    u = pos ? up / safe : (neg ? dn / safe : INFINITY);
    l = pos ? dn / safe : (neg ? up / safe : -INFINITY);
    /* numpy's max / min propagate a NaN */
    if (l != l || lmax != lmax) lmax = NAN; else if (l > lmax) lmax = l;
    if (u != u || umin != umin) umin = NAN; else if (u < umin) umin = u;
  }
  *lower = lmax;
  *upper = umin;
}

/* numpy.gradient(f, s), edge_order 1 (uniform spacing when every np.diff(s) is equal) */
static void gradient(ts_int N, const double* f, const double* s, double* out) {
  ts_int k;
  int uniform = 1;
  double d0 = s[1] - s[0];
  for (k = 1; k + 1 < N; ++k)
    if (!(s[k + 1] - s[k] == d0)) { uniform = 0; break; }
  for (k = 1; k + 1 < N; ++k) {
    if (uniform) {
      out[k] = (f[k + 1] - f[k - 1]) / (2. * d0);
    } else {
      double dx1 = s[k] - s[k - 1], dx2 = s[k + 1] - s[k];
      double a = -(dx2) / (dx1 * (dx1 + dx2)), b = (dx2 - dx1) / (dx1 * dx2),
             c = dx1 / (dx2 * (dx1 + dx2));
      out[k] = a * f[k - 1] + b * f[k] + c * f[k + 1];
    }
  }
  out[0] = (f[1] - f[0]) / (uniform ? d0 : s[1] - s[0]);
  out[N - 1] = (f[N - 1] - f[N - 2]) / (uniform ? d0 : s[N - 1] - s[N - 2]);
}

/* profile.hermite: value and d/ds of a cubic Hermite cell at tau */
static double hermite(const double* c, double h, double tau, double* slope) {
  double t2 = tau * tau, t3 = tau * tau * tau;
  if (slope)
    *slope = ((6 * t2 - 6 * tau) * c[0] + (3 * t2 - 4 * tau + 1) * h * c[2]
              + (-6 * t2 + 6 * tau) * c[1] + (3 * t2 - 2 * tau) * h * c[3]) / h;
  return ((2 * t3 - 3 * t2 + 1) * c[0] + (t3 - 2 * t2 + tau) * h * c[2]
          + (-2 * t3 + 3 * t2) * c[1] + (t3 - t2) * h * c[3]);
}

static double sgn(double v) { return v > 0 ? 1.0 : v < 0 ? -1.0 : v == 0 ? 0.0 : NAN; }

static double gap(const double* first, const double* second, double h, double m) {
  return hermite(first, h, m, 0) - hermite(second, h, m, 0);
}

/* phase_plane.illinois for one bracket [0, 1] of first - second */
static double illinois(const double* first, const double* second, double h, double f_lo,
                       double f_hi, ts_int steps) {
  double lo = 0.0, hi = 1.0;
  int side = 0;
  ts_int i;
  for (i = 0; i < steps; ++i) {
    double m = (lo * f_hi - hi * f_lo) / (f_hi != f_lo ? f_hi - f_lo : 1.0), f_m;
    int left;
    m = m < lo ? lo : m;   /* np.clip (a NaN stays) */
    m = m > hi ? hi : m;
    f_m = gap(first, second, h, m);
    left = sgn(f_m) == sgn(f_lo);
    if (left && side == -1) f_hi = 0.5 * f_hi;
    if (!left && side == 1) f_lo = 0.5 * f_lo;
    if (left) { lo = m; f_lo = f_m; } else { hi = m; f_hi = f_m; }
    side = left ? -1 : 1;
  }
  return fabs(f_lo) <= fabs(f_hi) ? lo : hi;
}

/* Inputs: N nodes s, the profile x and the sweeps' x_free (N - 1), K, K_free (N), the MVC
   x_mvc, stiff (N - 1, 0/1), the rows at the nodes A, B, C, D (N, R), lo, hi, eps (R),
   x_velocity, x_velocity_free, x_velocity_slope (N), consts: 1 - MVC_TOUCH_RELATIVE,
   1 + ROUND_OFF_RELATIVE, ON_CURVE_RELATIVE, 1 - ON_CURVE_RELATIVE, STIFF_STEP.
   Outputs: umin, umax, touch (N), mvc_slope (N); per cell da, db, chord_a, chord_b
   (0/1), kind (codes above), on_mvc (0/1), and for a crossing cell tau (else NaN), the
   crossing's x and the two arcs' slopes there (first, second). */
void ts_assemble(ts_int N, ts_int R, ts_int steps, const double* s, const double* x,
                 const double* x_free, const double* K, const double* K_free,
                 const double* x_mvc, const double* stiff, const double* A, const double* B,
                 const double* C, const double* D, const double* lo, const double* hi,
                 const double* eps, const double* x_vel, const double* x_vel_free,
                 const double* x_vel_slope, const double* consts, double* umin,
                 double* umax, double* touch, double* mvc_slope, double* scale,
                 double* dscale, double* stiff_up, double* stiff_dn, double* degen,
                 double* da, double* db, double* chord_a, double* chord_b, double* kind,
                 double* on_mvc, double* tau, double* xc, double* slope_f,
                 double* slope_b) {
  const double touch_f = consts[0], round_f = consts[1], on_rel = consts[2],
               on_f = consts[3], stiff_step = consts[4];
  ts_int k, r, Nc = N - 1;
  int any_velocity = 0;
  for (k = 0; k < N; ++k) {
    bounds(R, A + k * R, B + k * R, C + k * R, D + k * R, lo, hi, eps, x[k], &umin[k],
           &umax[k]);
    touch[k] = x[k] >= x_mvc[k] * touch_f;
  }
  /* _mvc_slope: differences, analytic where the joint-velocity limit sets the MVC */
  gradient(N, x_mvc, s, mvc_slope);
  for (k = 0; k < N; ++k) any_velocity |= x_mvc[k] >= x_vel[k] * on_f;
  if (any_velocity) {
    for (k = 0; k < N; ++k) {
      int finite = isfinite(x_vel_free[k]);
      scale[k] = finite ? x_vel[k] / (finite ? x_vel_free[k] : 1.0) : 1.0;
    }
    gradient(N, scale, s, dscale);
    for (k = 0; k < N; ++k)
      if (x_mvc[k] >= x_vel[k] * on_f) {
        int finite = isfinite(x_vel_free[k]);
        mvc_slope[k] = x_vel_slope[k] * scale[k] + (finite ? x_vel_free[k] : 0.0) * dscale[k];
      }
  }
  /* _losing_rows and _stiff_bounds per node */
  for (k = 0; k < N; ++k) {
    double xx = x[k] > 1e-300 ? x[k] : 1e-300, sq, upper_min = INFINITY,
           lower_max = -INFINITY, slope_up = 0.0, slope_dn = 0.0, hk;
    int lose = 0, first = 1;
    if (x[k] != x[k]) xx = x[k];
    sq = sqrt(xx);
    hk = k == 0 ? s[1] - s[0] : k == N - 1 ? s[N - 1] - s[N - 2]
         : (s[k + 1] - s[k] < s[k] - s[k - 1] ? s[k + 1] - s[k] : s[k] - s[k - 1]);
    for (r = 0; r < R; ++r) {
      double a = A[k * R + r], rest = B[k * R + r] * xx + C[k * R + r] * sq + D[k * R + r];
      int pos = a > eps[r], neg = a < -eps[r];
      double safe = (pos || neg) ? a : 1.0;
      double up = pos ? (hi[r] - rest) / safe : (neg ? (lo[r] - rest) / safe : INFINITY);
      double dn = pos ? (lo[r] - rest) / safe : (neg ? (hi[r] - rest) / safe : -INFINITY);
      double sl = fabs(2 * (B[k * R + r] + C[k * R + r] / (2 * sq)) / safe);
      int zero = fabs(a) <= eps[r];
      /* np.argmin / np.argmax: the first extreme (the first NaN, if any) */
      if (first || (upper_min == upper_min && (up != up || up < upper_min))) {
        upper_min = up;
        slope_up = sl;
      }
      if (first || (lower_max == lower_max && (dn != dn || dn > lower_max))) {
        lower_max = dn;
        slope_dn = sl;
      }
      first = 0;
      if (zero) {
        int near = (k > 0 && !(fabs(A[(k - 1) * R + r]) <= eps[r]))
                   || (k < N - 1 && !(fabs(A[(k + 1) * R + r]) <= eps[r]));
        lose |= near;
      }
    }
    stiff_up[k] = hk * slope_up > stiff_step;
    stiff_dn[k] = hk * slope_dn > stiff_step;
    degen[k] = lose && touch[k] && !(x_mvc[k] >= x_vel[k] * on_f);
  }
  for (k = 0; k < Nc; ++k) {
    double h = s[k + 1] - s[k];
    int clamped = x_free[k] > K[k + 1] * round_f + 1e-300;
    double kf = K_free[k] > 1e-300 ? K_free[k] : 1e-300;
    int on_b = clamped && (K_free[k] - x[k] <= on_rel * kf);
    int vel_a = x_mvc[k] >= x_vel[k] * on_f, vel_b = x_mvc[k + 1] >= x_vel[k + 1] * on_f;
    int on_curve = vel_a && vel_b;
    /* a slide: on the joint-velocity limit curve, or where neither sweep's arc fits */
    int slide = touch[k] != 0.0 && touch[k + 1] != 0.0 && (on_curve || (clamped && !on_b));
    int st_a = (on_b ? stiff_dn[k] : stiff_up[k]) != 0.0 && !slide;
    int st_b = (clamped ? stiff_dn[k + 1] : stiff_up[k + 1]) != 0.0 && !slide;
    int cross = clamped && !on_b && !slide;
    int code = slide ? K_S : clamped ? (on_b ? K_B : K_X) : K_F;
    if (K_free[k] != K_free[k]) kf = K_free[k];
    da[k] = on_b ? 2 * umin[k] : 2 * umax[k];
    db[k] = clamped ? 2 * umin[k + 1] : 2 * umax[k + 1];
    if (slide) { da[k] = mvc_slope[k]; db[k] = mvc_slope[k + 1]; }
    on_mvc[k] = slide && on_curve;
    tau[k] = NAN;
    xc[k] = slope_f[k] = slope_b[k] = NAN;
    if (cross) {
      /* the cubic the profile enters on (first) and the one it leaves on (second) */
      double first[4], second[4], lw, up_, dn_, g0, g1, t;
      int starts_on = touch[k] != 0.0, ends_on = touch[k + 1] != 0.0, at_start, at_end;
      bounds(R, A + (k + 1) * R, B + (k + 1) * R, C + (k + 1) * R, D + (k + 1) * R, lo, hi,
             eps, x_free[k], &lw, &up_);
      bounds(R, A + k * R, B + k * R, C + k * R, D + k * R, lo, hi, eps, K_free[k], &dn_,
             &lw);
      if (starts_on) {
        first[0] = x_mvc[k]; first[1] = x_mvc[k + 1];
        first[2] = mvc_slope[k]; first[3] = mvc_slope[k + 1];
      } else {
        first[0] = x[k]; first[1] = x_free[k]; first[2] = 2 * umax[k]; first[3] = 2 * up_;
      }
      if (ends_on) {
        second[0] = x_mvc[k]; second[1] = x_mvc[k + 1];
        second[2] = mvc_slope[k]; second[3] = mvc_slope[k + 1];
      } else {
        second[0] = K_free[k]; second[1] = x[k + 1]; second[2] = 2 * dn_;
        second[3] = 2 * umin[k + 1];
      }
      code = starts_on ? K_MX : (ends_on ? K_XM : K_X);
      g0 = gap(first, second, h, 0.0);
      g1 = gap(first, second, h, 1.0);
      t = illinois(first, second, h, g0 < 0.0 ? g0 : (g0 != g0 ? g0 : 0.0), g1, steps);
      if (g0 >= 0) t = 0.0;
      xc[k] = hermite(second, h, t, &slope_b[k]);
      hermite(first, h, t, &slope_f[k]);
      tau[k] = t;
      at_start = t <= on_rel;
      at_end = t >= 1 - on_rel;
      da[k] = at_start ? second[2] : first[2];
      db[k] = at_end ? first[3] : second[3];
      on_mvc[k] = (at_start ? ends_on : (at_end ? starts_on : 0)) && on_curve;
    }
    chord_a[k] = degen[k] != 0.0 || (stiff[k] != 0.0 && st_a);
    chord_b[k] = degen[k + 1] != 0.0 || (stiff[k] != 0.0 && st_b);
    if (stiff[k] != 0.0) code |= K_STIFF;
    if (degen[k] != 0.0 || degen[k + 1] != 0.0) code |= K_DEGEN;
    kind[k] = (double)code;
  }
}
