/* The on-line estimator's per-sample loop (timescale.online.estimation.RecursiveEstimator.feed)
   in C: for each sample, the second-order low-pass of both sides of z = H phi, the
   torque-step hold-off, and one step of recursive least squares in Kalman form (drift,
   excitation gate, noise level from the innovations, the covariance kept under the prior
   by clipping its eigenvalues in the prior's metric, the estimate kept in its box).

   The same operations as the numpy loop it stands in for, which stays as the twin the
   tests hold it to (1e-10): sums run in another order, the gain comes from a Cholesky
   rather than an LU solve, the eigenvalues from cyclic Jacobi rather than LAPACK - each a
   round-off difference. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef TS_INT_DEFINED
#define TS_INT_DEFINED
typedef long long ts_int;
#endif

/* y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2 on k values; state (4 k): x1, x2, y1, y2 */
static void lowpass(ts_int k, const double* c, const double* x, double* st, double* started,
                    double* y) {
  ts_int i;
  if (!*started) {
    for (i = 0; i < k; ++i) st[i] = st[k + i] = st[2 * k + i] = st[3 * k + i] = x[i];
    *started = 1.0;
  }
  for (i = 0; i < k; ++i) {
    double yi = c[0] * x[i] + c[1] * st[i] + c[2] * st[k + i] - c[3] * st[2 * k + i]
                - c[4] * st[3 * k + i];
    st[k + i] = st[i];
    st[i] = x[i];
    st[3 * k + i] = st[2 * k + i];
    st[2 * k + i] = yi;
    y[i] = yi;
  }
}

/* eigen-decomposition of the symmetric m x m matrix a (destroyed) by cyclic Jacobi:
   eigenvalues in d, eigenvectors in the columns of v */
static void jacobi(ts_int m, double* a, double* d, double* v) {
  ts_int i, j, p, q, sweep;
  for (i = 0; i < m; ++i)
    for (j = 0; j < m; ++j) v[i * m + j] = i == j ? 1.0 : 0.0;
  for (sweep = 0; sweep < 60; ++sweep) {
    double off = 0.0, total = 0.0;
    for (i = 0; i < m; ++i)
      for (j = 0; j < m; ++j) {
        total += a[i * m + j] * a[i * m + j];
        if (i != j) off += a[i * m + j] * a[i * m + j];
      }
    if (off <= 1e-30 * total) break;
    for (p = 0; p < m; ++p)
      for (q = p + 1; q < m; ++q) {
        double apq = a[p * m + q], theta, t, c, s, g = 100.0 * fabs(apq);
        /* an off-diagonal entry below the diagonal's round-off is zero (Numerical
           Recipes' test): without it the last sweeps chase rounding for ever */
        if (sweep > 3 && fabs(a[p * m + p]) + g == fabs(a[p * m + p])
            && fabs(a[q * m + q]) + g == fabs(a[q * m + q])) {
          a[p * m + q] = a[q * m + p] = 0.0;
          continue;
        }
        if (apq == 0.0) continue;
        theta = (a[q * m + q] - a[p * m + p]) / (2.0 * apq);
        t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        c = 1.0 / sqrt(t * t + 1.0);
        s = t * c;
        for (i = 0; i < m; ++i) {        /* columns p, q */
          double aip = a[i * m + p], aiq = a[i * m + q];
          a[i * m + p] = c * aip - s * aiq;
          a[i * m + q] = s * aip + c * aiq;
        }
        for (j = 0; j < m; ++j) {        /* rows p, q */
          double apj = a[p * m + j], aqj = a[q * m + j];
          a[p * m + j] = c * apj - s * aqj;
          a[q * m + j] = s * apj + c * aqj;
        }
        for (i = 0; i < m; ++i) {
          double vip = v[i * m + p], viq = v[i * m + q];
          v[i * m + p] = c * vip - s * viq;
          v[i * m + q] = s * vip + c * viq;
        }
      }
  }
  for (i = 0; i < m; ++i) d[i] = a[i * m + i];
}

/* P with its eigenvalues clipped to 1 in the metric of the prior (w = sqrt(diag P0)) */
static void clipped(ts_int m, double* P, const double* w, double* work) {
  double *a = work, *d = work + m * m, *v = work + m * m + m, top = 0.0, big = -INFINITY;
  ts_int i, j, k;
  for (i = 0; i < m; ++i) {
    double row = 0.0;
    for (j = 0; j < m; ++j) {
      a[i * m + j] = P[i * m + j] / (w[i] * w[j]);
      row += fabs(a[i * m + j]);
    }
    if (row > top) top = row;
  }
  if (top <= 1.0) return;                    /* Gershgorin: every eigenvalue <= 1 */
  /* every eigenvalue <= 1 also where I - a has a Cholesky factor (a few hundred flops,
     against the decomposition's tens of thousands); v holds the factor */
  {
    int psd = 1;
    for (j = 0; j < m && psd; ++j) {
      double djj = 1.0 - a[j * m + j];
      for (k = 0; k < j; ++k) djj -= v[j * m + k] * v[j * m + k];
      if (!(djj > 0)) { psd = 0; break; }
      v[j * m + j] = sqrt(djj);
      for (i = j + 1; i < m; ++i) {
        double x = -a[i * m + j];
        for (k = 0; k < j; ++k) x -= v[i * m + k] * v[j * m + k];
        v[i * m + j] = x / v[j * m + j];
      }
    }
    if (psd) return;
  }
  jacobi(m, a, d, v);
  for (i = 0; i < m; ++i) if (d[i] > big) big = d[i];
  if (big <= 1.0) return;
  for (i = 0; i < m; ++i)
    for (j = 0; j < m; ++j) {
      double sum = 0.0;
      for (k = 0; k < m; ++k) sum += v[i * m + k] * (d[k] < 1.0 ? d[k] : 1.0) * v[j * m + k];
      P[i * m + j] = sum * (w[i] * w[j]);
    }
}

/* One RLS step on the filtered rows h (n x m) and z (n); returns whether it updated. */
static int update(ts_int n, ts_int m, const double* h, const double* z, int use, double* phi,
                  double* P, double* noise_var, double* largest, const double* Q,
                  const double* w, const double* lower, const double* upper,
                  const double* consts, double* work) {
  double size = 0.0, floor = consts[0], forget = consts[1], var0 = consts[2];
  double *innov = work, *HP = innov + n, *S = HP + n * m, *clip = S + n * n;
  ts_int i, j, k;
  int did = 0;
  for (i = 0; i < m * m; ++i) P[i] += Q[i];
  for (i = 0; i < n * m; ++i) if (fabs(h[i]) > size) size = fabs(h[i]);
  if (size > *largest) *largest = size;
  if (use && size > floor * *largest && size > 0) {
    for (i = 0; i < n; ++i) {
      double hp = 0.0, v;
      for (j = 0; j < m; ++j) hp += h[i * m + j] * phi[j];
      innov[i] = z[i] - hp;
      v = (1 - forget) * noise_var[i] + forget * innov[i] * innov[i];
      noise_var[i] = v > var0 ? v : var0;
    }
    for (i = 0; i < n; ++i)
      for (j = 0; j < m; ++j) {
        double sum = 0.0;
        for (k = 0; k < m; ++k) sum += h[i * m + k] * P[k * m + j];
        HP[i * m + j] = clip[i * m + j] = sum;   /* (clip keeps H P: the solve overwrites HP) */
      }
    for (i = 0; i < n; ++i)
      for (j = 0; j < n; ++j) {
        double sum = 0.0;
        for (k = 0; k < m; ++k) sum += HP[i * m + k] * h[j * m + k];
        S[i * n + j] = sum + (i == j ? noise_var[i] : 0.0);
      }
    /* S = L L^T (symmetric positive definite: the noise variances are > 0) */
    for (j = 0; j < n; ++j) {
      double dj = S[j * n + j];
      for (k = 0; k < j; ++k) dj -= S[j * n + k] * S[j * n + k];
      if (!(dj > 0)) return -1;
      S[j * n + j] = sqrt(dj);
      for (i = j + 1; i < n; ++i) {
        double sij = S[i * n + j];
        for (k = 0; k < j; ++k) sij -= S[i * n + k] * S[j * n + k];
        S[i * n + j] = sij / S[j * n + j];
      }
    }
    /* G^T = S^-1 HP, column by column of HP: forward then back substitution, in place */
    for (j = 0; j < m; ++j) {
      for (i = 0; i < n; ++i) {
        double x = HP[i * m + j];
        for (k = 0; k < i; ++k) x -= S[i * n + k] * HP[k * m + j];
        HP[i * m + j] = x / S[i * n + i];
      }
      for (i = n - 1; i >= 0; --i) {
        double x = HP[i * m + j];
        for (k = i + 1; k < n; ++k) x -= S[k * n + i] * HP[k * m + j];
        HP[i * m + j] = x / S[i * n + i];
      }
    }
    /* phi += G innov; P -= G H P */
    for (j = 0; j < m; ++j) {
      double sum = 0.0;
      for (i = 0; i < n; ++i) sum += HP[i * m + j] * innov[i];
      phi[j] += sum;
    }
    {
      const double* hp = clip;     /* H P, kept from before the solve */
      double* dP = clip + n * m;   /* G H P (m x m) */
      for (i = 0; i < m; ++i)
        for (j = 0; j < m; ++j) {
          double sum = 0.0;
          for (k = 0; k < n; ++k) sum += HP[k * m + i] * hp[k * m + j];
          dP[i * m + j] = sum;
        }
      for (i = 0; i < m * m; ++i) P[i] -= dP[i];
    }
    did = 1;
  }
  for (i = 0; i < m; ++i)
    for (j = i + 1; j < m; ++j) {
      double s = 0.5 * (P[i * m + j] + P[j * m + i]);
      P[i * m + j] = P[j * m + i] = s;
    }
  clipped(m, P, w, clip);
  for (j = 0; j < m; ++j) {
    if (phi[j] < lower[j]) phi[j] = lower[j];
    if (phi[j] > upper[j]) phi[j] = upper[j];
  }
  return did;
}

/* One sample: its rows h (n m) and z (n) before the filters, jump 1 where a torque step
   (or the stream's start) restarts the hold-off; the state and constants as ts_rls_feed's;
   hf (n m), zf (n) and work (TS_RLS_WORK(n, m)) scratch.  Returns 1 if it updated, 0 if
   not, -1 (a covariance that lost its definiteness). */
#define TS_RLS_WORK(n, m) ((n) + (n) * (m) + (n) * (n) + 2 * (m) * (m) + 2 * (m) + (n) * (m) \
                           + (m) * (m))
static int rls_sample(ts_int n, ts_int m, const double* h, const double* z, double jump,
                      const double* filter, ts_int hold, double* fh, double* fz,
                      double* started, double* quiet, double* phi, double* P,
                      double* noise_var, double* largest, double* updates, const double* Q,
                      const double* w, const double* lower, const double* upper,
                      const double* consts, double* hf, double* zf, double* work) {
  int flag;
  lowpass(n * m, filter, h, fh, &started[0], hf);
  lowpass(n, filter, z, fz, &started[1], zf);
  *quiet = jump != 0.0 ? 0.0 : *quiet + 1.0;
  flag = update(n, m, hf, zf, *quiet > (double)hold, phi, P, noise_var, largest, Q, w,
                lower, upper, consts, work);
  if (flag > 0) *updates += 1.0;
  return flag;
}

#ifndef TS_RLS_EXPORT
/* The samples 0..N-1: rows h (N, n, m) and z (N, n) before the filters, jump (N) 1 where
   a torque step (or the stream's start) restarts the hold-off.  State, updated in place:
   filter states fh (4 n m) and fz (4 n) with their started flags (2), quiet (1: samples
   since the last jump), phi (m), P (m m), noise_var (n), largest (1), updates (1).
   Constants: filter (b0, b1, b2, a1, a2), hold, Q (m m), w (m), lower, upper (m),
   consts (excitation floor, forgetting, noise_std^2).  out (N, m): phi after each
   sample.  Returns 0, -1 (a covariance that lost its definiteness), -2 (no memory). */
int ts_rls_feed(ts_int N, ts_int n, ts_int m, const double* h, const double* z,
                const double* jump, const double* filter, ts_int hold, double* fh,
                double* fz, double* started, double* quiet, double* phi, double* P,
                double* noise_var, double* largest, double* updates, const double* Q,
                const double* w, const double* lower, const double* upper,
                const double* consts, double* out) {
  ts_int s;
  double* hf = (double*)malloc(sizeof(double) * (size_t)(n * m + n + TS_RLS_WORK(n, m)));
  double *zf, *work;
  int flag = 0;
  if (!hf) return -2;
  zf = hf + n * m;
  work = zf + n;
  for (s = 0; s < N && !flag; ++s) {
    flag = rls_sample(n, m, h + s * n * m, z + s * n, jump[s], filter, hold, fh, fz, started,
                      quiet, phi, P, noise_var, largest, updates, Q, w, lower, upper, consts,
                      hf, zf, work);
    if (flag > 0) flag = 0;
    memcpy(out + s * m, phi, sizeof(double) * (size_t)m);
  }
  free(hf);
  return flag;
}
#endif
