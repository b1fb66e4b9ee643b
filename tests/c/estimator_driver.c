/* Test driver for the exported estimator (tests/test_export_estimator.py).
 * "feed": reads q, qd, tau (TS_N each) per sample from stdin and prints, per sample, what
 * ts_estimator_feed returned and the estimate after it; at the end "model", what
 * ts_estimate_model returned for the last estimate, and the model.
 * "model": reads estimates (TS_ESTIMATES each) and prints, per estimate, what
 * ts_estimate_model returned and the model. */
#include <stdio.h>
#include <string.h>
#include "timescale_online.h"

static void print_model(const double *phi) {
  double model[TS_MODEL_PARAMETERS] = {0};
  int i, status = ts_estimate_model(phi, model);
  printf("%d", status);
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i) printf(" %.17g", model[i]);
  printf("\n");
}

int main(int argc, char **argv) {
  double q[TS_N], qd[TS_N], tau[TS_N], phi[TS_ESTIMATES];
  int i, got;
  if (argc > 1 && strcmp(argv[1], "model") == 0) {
    while (1) {
      for (i = 0; i < TS_ESTIMATES; ++i) if (scanf("%lf", &phi[i]) != 1) return 0;
      print_model(phi);
    }
  }
  ts_estimator_init();
  while (1) {
    got = 1;
    for (i = 0; i < TS_N && got; ++i) got = scanf("%lf", &q[i]) == 1;
    for (i = 0; i < TS_N && got; ++i) got = scanf("%lf", &qd[i]) == 1;
    for (i = 0; i < TS_N && got; ++i) got = scanf("%lf", &tau[i]) == 1;
    if (!got) break;
    printf("%d", ts_estimator_feed(q, qd, tau));
    ts_estimate(phi);
    for (i = 0; i < TS_ESTIMATES; ++i) printf(" %.17g", phi[i]);
    printf("\n");
  }
  printf("model ");
  ts_estimate(phi);
  print_model(phi);
  return 0;
}
