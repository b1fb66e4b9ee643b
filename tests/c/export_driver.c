/* Test driver for the exported on-line step (tests/test_export_c.py).  With the model as
 * data (TS_MODEL_PARAMETERS defined), it first reads that many doubles and prints what
 * ts_set_model returned.  Then it reads q, qd, dt per sample from stdin and prints the
 * initial state, then status, s, sdot, xf, sddot and tau per line.  Built with
 * -DTS_PROFILE_SWAP, it first reads K and M, then a profile of M cells (s: M + 1 values,
 * xa, xb, da, db: M each), hands it to ts_set_profile before sample K and prints what
 * that returned ("set R" in its place among the lines); at the end it starts again
 * (ts_init) and prints the first sample's step once more ("again ...").  Its output is
 * line-buffered, so that a simulated plant can read each sample's torque and answer with
 * the next measurement (tests/test_export_plan_checks.py). */
#include <stdio.h>
#include "timescale_online.h"
int main(void) {
  ts_state st; ts_output out; double q[TS_N], qd[TS_N], dt; int i;
  double q0[TS_N], qd0[TS_N], dt0 = 0.0;
  setvbuf(stdout, NULL, _IOLBF, 0);   /* a line per sample: a plant may answer each one */
#ifdef TS_MODEL_PARAMETERS
  double model[TS_MODEL_PARAMETERS];
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i) if (scanf("%lf", &model[i]) != 1) return 1;
  printf("%d\n", ts_set_model(model));
#endif
#ifdef TS_PROFILE_SWAP
  static double ps[TS_PROFILE_CAPACITY + 2], pc[4][TS_PROFILE_CAPACITY + 1];
  int swap_at, cells, k = 0, j;
  if (scanf("%d %d", &swap_at, &cells) != 2 || cells > TS_PROFILE_CAPACITY + 1) return 1;
  for (i = 0; i <= cells; ++i) if (scanf("%lf", &ps[i]) != 1) return 1;
  for (j = 0; j < 4; ++j)
    for (i = 0; i < cells; ++i) if (scanf("%lf", &pc[j][i]) != 1) return 1;
#endif
  ts_init(&st);
  printf("%.17g %.17g %.17g\n", st.s, st.sdot, st.xf);
  while (1) {
#ifdef TS_PROFILE_SWAP
    if (k++ == swap_at)
      printf("set %d\n", ts_set_profile(&st, cells, ps, pc[0], pc[1], pc[2], pc[3]));
#endif
    int got = 1;
    for (i = 0; i < TS_N && got; ++i) got = scanf("%lf", &q[i]) == 1;
    for (i = 0; i < TS_N && got; ++i) got = scanf("%lf", &qd[i]) == 1;
    if (got) got = scanf("%lf", &dt) == 1;
    if (!got) {
#ifdef TS_PROFILE_SWAP
      ts_init(&st);
      ts_step(&st, q0, qd0, dt0, &out);
      printf("again %d %.17g %.17g %.17g %.17g", out.status, out.s, out.sdot, st.xf, out.sddot);
      for (i = 0; i < TS_N; ++i) printf(" %.17g", out.tau[i]);
      printf("\n");
#endif
      return 0;
    }
    if (dt0 == 0.0) {
      for (i = 0; i < TS_N; ++i) { q0[i] = q[i]; qd0[i] = qd[i]; }
      dt0 = dt;
    }
    ts_step(&st, q, qd, dt, &out);
    printf("%d %.17g %.17g %.17g %.17g", out.status, out.s, out.sdot, st.xf, out.sddot);
    for (i = 0; i < TS_N; ++i) printf(" %.17g", out.tau[i]);
    printf("\n");
  }
}
