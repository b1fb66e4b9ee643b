"""CasADi's generated C, patched: helpers of its runtime replaced by equivalent ones
(:data:`SOURCE_PATCHES`, applied by :func:`patch_source` to every library
:mod:`timescale.codegen.compile` builds) - the same values for every input, written so
that the compiler inlines them and does not branch on data.
"""

from __future__ import annotations

#: C helpers of CasADi's generated code replaced by equivalent ones: ``(CasADi's text,
#: ours)``, applied where the text is found (:func:`patch_source`).  Each computes what
#: CasADi's does, bit for bit, for every input; inlined into a caller, the compiler may
#: fuse multiply-adds across them differently (``-march=native``), a rounding-level change.
#:
#: * ``casadi_low``'s binary search (an interpolant's ``lookup_mode`` ``binary``): the
#:   same cell, the largest ``j <= ng - 2`` with ``grid[j] <= x`` (0 below ``grid[1]``,
#:   ``ng - 2`` for NaN), found by a fixed number of halvings whose step is a
#:   conditional move - no data-dependent branch to mispredict;
#: * ``casadi_interpn`` in one dimension (every lookup of the closed-loop step): the
#:   same two weighted rows, ``res = 0; res += (1 - alpha) v_j; res += alpha v_j+1``,
#:   element by element, without the generic corner loop, work arrays and clearing;
#: * ``casadi_fmin`` / ``casadi_fmax``: C99 ``fmin`` / ``fmax`` (as glibc computes them:
#:   the second operand on a tie, the other operand where one is NaN) written out, so
#:   the compiler inlines them instead of calling libm.
_INTERPN = ("void casadi_interpn(casadi_real* res, casadi_int ndim, const casadi_real* grid, "
            "const casadi_int* offset, const casadi_real* values, const casadi_real* x, "
            "const casadi_int* lookup_mode, casadi_int m, casadi_int* iw, casadi_real* w) {\n")
SOURCE_PATCHES = (
    ("""    case 2:
      {
        casadi_int start, stop, pivot;
        if (ng<2 || x<grid[1]) return 0;
        if (x>grid[ng-1]) return ng-2;
        start = 0;
        stop  = ng-1;
        while (1) {
          pivot = (stop+start)/2;
          if (x < grid[pivot]) {
            if (pivot==stop) return pivot;
            stop = pivot;
          } else {
            if (pivot==start) return pivot;
            start = pivot;
          }
        }
      }
""", """    case 2:
      {
        const casadi_real* base = grid;
        casadi_int len = ng-1, half;
        if (x != x) return ng<2 ? 0 : ng-2;
        while (len > 1) {
          half = len/2;
          base = base[half] <= x ? base + half : base;
          len -= half;
        }
        return base - grid;
      }
"""),
    (_INTERPN + """  casadi_real* alpha;
  casadi_int *index, *corner;
""", _INTERPN + """  casadi_real* alpha;
  casadi_int *index, *corner;
  if (ndim == 1) {
    const casadi_real *g = grid + offset[0], *v0, *v1;
    casadi_real xi = x ? x[0] : 0, a;
    casadi_int j = casadi_low(xi, g, offset[1]-offset[0], lookup_mode[0]), i;
    a = (xi-g[j])/(g[j+1]-g[j]);
    v0 = values + j*m;
    v1 = v0 + m;
    for (i=0; i<m; ++i) {
      res[i] = 0;
      res[i] += (1-a)*v0[i];
      res[i] += a*v1[i];
    }
    return;
  }
"""),
    ("""casadi_real casadi_fmax(casadi_real x, casadi_real y) {
/* Pre-c99 compatibility */
#if __STDC_VERSION__ < 199901L
  return x>y ? x : y;
#else
  return fmax(x, y);
#endif
}""", """casadi_real casadi_fmax(casadi_real x, casadi_real y) {
  return (x > y || y != y) ? x : y;
}"""),
    ("""casadi_real casadi_fmin(casadi_real x, casadi_real y) {
/* Pre-c99 compatibility */
#if __STDC_VERSION__ < 199901L
  return x<y ? x : y;
#else
  return fmin(x, y);
#endif
}""", """casadi_real casadi_fmin(casadi_real x, casadi_real y) {
  return (x < y || y != y) ? x : y;
}"""),
)


def patch_source(text: str) -> str:
    """Generated C with :data:`SOURCE_PATCHES` applied (each where its text is found)."""
    for old, new in SOURCE_PATCHES:
        text = text.replace(old, new)
    return text
