/* Test driver for the exported re-planner (tests/test_export_replanner.py).  Reads the
 * controller's model (TS_MODEL_PARAMETERS doubles) and prints what ts_set_model returned;
 * then per line a state "s sdot xf" and prints what ts_replan_profile returned, the number
 * of cells and the profile (s: cells + 1 values, then xa, xb, da, db: cells each); with
 * the argument "set", what ts_replan returned and the state's x_f after it instead; with
 * "reset", ts_reset_model is called after ts_set_model (the exported model again). */
#include <stdio.h>
#include <string.h>
#include "timescale_online.h"

int main(int argc, char **argv) {
  static double model[TS_MODEL_PARAMETERS], s[TS_PROFILE_CAPACITY + 1],
      xa[TS_PROFILE_CAPACITY], xb[TS_PROFILE_CAPACITY], da[TS_PROFILE_CAPACITY],
      db[TS_PROFILE_CAPACITY];
  int i, cells, status, set = argc > 1 && strcmp(argv[1], "set") == 0;
  ts_state state;
  for (i = 0; i < TS_MODEL_PARAMETERS; ++i) if (scanf("%lf", &model[i]) != 1) return 1;
  printf("%d\n", ts_set_model(model));
  if (argc > 1 && strcmp(argv[1], "reset") == 0) ts_reset_model();
  ts_init(&state);
  while (scanf("%lf %lf %lf", &state.s, &state.sdot, &state.xf) == 3) {
    if (set) {
      status = ts_replan(&state);
      printf("%d %.17g\n", status, state.xf);
      continue;
    }
    cells = 0;
    status = ts_replan_profile(&state, &cells, s, xa, xb, da, db);
    printf("%d %d", status, cells);
    if (status == 0) {
      for (i = 0; i <= cells; ++i) printf(" %.17g", s[i]);
      for (i = 0; i < cells; ++i) printf(" %.17g", xa[i]);
      for (i = 0; i < cells; ++i) printf(" %.17g", xb[i]);
      for (i = 0; i < cells; ++i) printf(" %.17g", da[i]);
      for (i = 0; i < cells; ++i) printf(" %.17g", db[i]);
    }
    printf("\n");
  }
  return 0;
}
