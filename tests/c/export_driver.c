/* Test driver for the exported on-line step (tests/test_export_c.py).  With the model as
 * data (TS_MODEL_PARAMETERS defined), it first reads that many doubles and prints what
 * ts_set_model returned.  Then it reads q, qd, dt per sample from stdin and prints the
 * initial state, then status, s, sdot, xf, sddot and tau per line. */
#include <stdio.h>
#include "timescale_online.h"
int main(void) {
  ts_state st; ts_output out; double q[TS_N], qd[TS_N], dt; int i;
#ifdef TS_MODEL_PARAMETERS
  double model[TS_MODEL_PARAMETERS];
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i) if (scanf("%lf", &model[i]) != 1) return 1;
  printf("%d\n", ts_set_model(model));
#endif
  ts_init(&st);
  printf("%.17g %.17g %.17g\n", st.s, st.sdot, st.xf);
  while (1) {
    for (i = 0; i < TS_N; ++i) if (scanf("%lf", &q[i]) != 1) return 0;
    for (i = 0; i < TS_N; ++i) if (scanf("%lf", &qd[i]) != 1) return 0;
    if (scanf("%lf", &dt) != 1) return 0;
    ts_step(&st, q, qd, dt, &out);
    printf("%d %.17g %.17g %.17g %.17g", out.status, out.s, out.sdot, st.xf, out.sddot);
    for (i = 0; i < TS_N; ++i) printf(" %.17g", out.tau[i]);
    printf("\n");
  }
}
