/* The planner core: the C that timescale.planning calls, built once into one shared
   library at `pip install .` (setup.py) and loaded by timescale.planning.core, which
   reads its ctypes declarations from this header - so every struct and prototype
   here must stay on the plain forms that loader parses:

     typedef struct { <type> <name>, *<name>; ... } <name>;   (one field group a line)
     <type> ts_<name>(<type> <name>, ...);                     (one prototype a statement)

   with <type> one of ts_int, int, double, and pointers to those or to a struct above.
   Arrays are row-major doubles; (N, R) means N points of R constraint rows.  The same
   files are compiled into the program `timescale export-c --algorithm alg3` writes. */
#ifndef TIMESCALE_CORE_H
#define TIMESCALE_CORE_H

#ifndef TS_INT_DEFINED
#define TS_INT_DEFINED
typedef long long ts_int;
#endif

/* Constraint rows at N points: lo <= A s'' + B s'^2 + C s' + D <= hi, row by row; a row
   with |A| <= eps bounds s' only (a zero-inertia point, a1 = 0).  x_velocity: the
   joint-velocity limit's bound on s'^2 at each point (inf where none). */
typedef struct {
  ts_int N, R;
  const double *A, *B, *C, *D;
  const double *lo, *hi, *eps;
  const double *x_velocity;
} ts_rows;

/* The maximum velocity curve (mvc_kernel.c): per point, the largest s'^2 up to which
   the rows' s'' interval [max lower, min upper] stays non-empty from rest (and the rows
   that bound s' alone hold), capped at x_cap and x_velocity; -1 where even s' = 0 is
   infeasible.  round_off: the relative slack of the feasibility test at rest. */
void ts_mvc(const ts_rows *rows, double x_cap, double round_off, double *x_mvc);

/* One sweep over N cells (sweep_kernel.c): coef (N, 12 R) the rows' A, B, C, D at each
   cell's start, middle and end; lo, hi, eps (R); h, cap (N); upper: 1 forward (u_max),
   0 backward (u_min).  Writes x_next, x_free, stiff (N each). */
void ts_sweep(ts_int N, ts_int R, int upper, double x0, const double *coef,
              const double *lo, const double *hi, const double *eps, const double *h,
              const double *cap, double stiff_step, ts_int solve_steps, double *x_next,
              double *x_free, double *stiff);

/* The assembly's per-node and per-cell numbers (assemble_kernel.c, where the arguments
   are described). */
void ts_assemble(ts_int N, ts_int R, ts_int steps, const double *s, const double *x,
                 const double *x_free, const double *K, const double *K_free,
                 const double *x_mvc, const double *stiff, const double *A, const double *B,
                 const double *C, const double *D, const double *lo, const double *hi,
                 const double *eps, const double *x_vel, const double *x_vel_free,
                 const double *x_vel_slope, const double *consts, double *umin,
                 double *umax, double *touch, double *mvc_slope, double *scale,
                 double *dscale, double *stiff_up, double *stiff_dn, double *degen,
                 double *da, double *db, double *chord_a, double *chord_b, double *kind,
                 double *on_mvc, double *tau, double *xc, double *slope_f,
                 double *slope_b);

/* The certification of a profile's cubic cells at sample points (certify_kernel.c,
   where the arguments are described).  Returns 0, or -1 when out of memory. */
int ts_certify(ts_int groups, ts_int P, ts_int R, ts_int J, double bound, const ts_int *k,
               const double *tau, const double *s, const ts_int *row_of, const double *xa,
               const double *xb, const double *da, const double *db, const double *h,
               const double *A, const double *B, const double *C, const double *D,
               const double *lo, const double *hi, const double *xv, double *excess,
               double *vexcess, double *top, double *top_s, ts_int *top_row, double *vtop,
               double *vtop_s);

#endif
