/* Test driver for the exported step's refusals (tests/test_step_faults.py).  Reads one
 * command per line from stdin:
 *   i                  ts_init; prints "init s sdot xf"
 *   x S SDOT XF        sets the state's fields by hand (no output)
 *   m q.. qd.. dt      one ts_step (TS_N values each of q and qd); prints
 *                      "status s sdot xf sddot tau.." (the state after the step)
 * Numbers are read by strtod, so "nan" and "inf" are accepted. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "timescale_online.h"

static int numbers(char *text, double *out, int count) {
  int i;
  char *end;
  for (i = 0; i < count; ++i) {
    out[i] = strtod(text, &end);
    if (end == text) return 0;
    text = end;
  }
  return 1;
}

int main(void) {
  static char line[1 << 16];
  ts_state st; ts_output out;
  double v[2 * TS_N + 1];
  int i;
  ts_init(&st);
  while (fgets(line, sizeof line, stdin)) {
    if (line[0] == 'i') {
      ts_init(&st);
      printf("init %.17g %.17g %.17g\n", st.s, st.sdot, st.xf);
    } else if (line[0] == 'x') {
      if (!numbers(line + 1, v, 3)) return 1;
      st.s = v[0]; st.sdot = v[1]; st.xf = v[2];
    } else if (line[0] == 'm') {
      if (!numbers(line + 1, v, 2 * TS_N + 1)) return 1;
      ts_step(&st, v, v + TS_N, v[2 * TS_N], &out);
      printf("%d %.17g %.17g %.17g %.17g", out.status, st.s, st.sdot, st.xf, out.sddot);
      for (i = 0; i < TS_N; ++i) printf(" %.17g", out.tau[i]);
      printf("\n");
    } else if (strlen(line) > 1) {
      return 1;
    }
  }
  return 0;
}
