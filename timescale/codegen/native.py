"""Evaluating compiled functions from numpy: :class:`NativeBatch` runs a library's
function on N points, or as a recurrence over N steps, in one C call (the loop of
:data:`_BATCH_C`, compiled into every library :mod:`timescale.codegen.compile` builds), and
:class:`Evaluator` is the one interface every caller uses - a point, a batch, a scan -
natively where the function was compiled, else on CasADi's virtual machine.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import CompilationError

_BATCH_C = r"""
#include <stdlib.h>
typedef long long int ts_int;
typedef int (*ts_eval)(const double**, double**, ts_int*, double*, int);
typedef int (*ts_work)(ts_int*, ts_int*, ts_int*, ts_int*);

/* Evaluate f at n points.  With initial == NULL, a batch: input i of point p is
   in[i] + p in_stride[i].  Otherwise a recurrence: input 0 is the state, initial
   for p = 0 and output 0 of point p - 1 after that (out[0] holds the states). */
static int run(ts_eval f, ts_work work, ts_int n, const double* initial,
               ts_int n_in, const double* const* in, const ts_int* in_stride,
               ts_int n_out, double* const* out, const ts_int* out_stride) {
  ts_int sz_arg, sz_res, sz_iw, sz_w, p, i;
  int flag = 0;
  if (work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return -1;
  if (sz_arg < n_in) sz_arg = n_in;
  if (sz_res < n_out) sz_res = n_out;
  const double** arg = (const double**)calloc((size_t)sz_arg, sizeof(double*));
  double** res = (double**)calloc((size_t)sz_res, sizeof(double*));
  ts_int* iw = (ts_int*)malloc(sizeof(ts_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  double* w = (double*)malloc(sizeof(double) * (size_t)(sz_w > 0 ? sz_w : 1));
  if (!arg || !res || !iw || !w) flag = -2;
  for (p = 0; p < n && !flag; ++p) {
    for (i = 0; i < n_in; ++i) arg[i] = in[i] + p * in_stride[i];
    if (initial) arg[0] = p == 0 ? initial : out[0] + (p - 1) * out_stride[0];
    for (i = 0; i < n_out; ++i) res[i] = out[i] + p * out_stride[i];
    flag = f(arg, res, iw, w, 0);
  }
  free(arg); free(res); free(iw); free(w);
  return flag;
}

int timescale_batch(ts_eval f, ts_work work, ts_int n_points,
                    ts_int n_in, const double* const* in, const ts_int* in_stride,
                    ts_int n_out, double* const* out, const ts_int* out_stride) {
  return run(f, work, n_points, 0, n_in, in, in_stride, n_out, out, out_stride);
}

int timescale_scan(ts_eval f, ts_work work, ts_int n_steps, const double* initial,
                   ts_int n_in, const double* const* in, const ts_int* in_stride,
                   ts_int n_out, double* const* out, const ts_int* out_stride) {
  return run(f, work, n_steps, initial, n_in, in, in_stride, n_out, out, out_stride);
}
"""


class NativeBatch:
    """Evaluates a compiled function on N points in one C call (see :data:`_BATCH_C`).

    Inputs and outputs are dense; a point's values lie contiguous in CasADi's
    column-major order.  Built by :func:`~timescale.codegen.compile.compile_functions`.
    """

    def __init__(self, lib_path: Path, fn: ca.Function) -> None:
        self.lib = ctypes.CDLL(str(lib_path))
        name = fn.name()
        self._eval = ctypes.cast(getattr(self.lib, name), ctypes.c_void_p)
        self._work = ctypes.cast(getattr(self.lib, f"{name}_work"), ctypes.c_void_p)
        self._batch = self.lib.timescale_batch
        self._batch.restype = ctypes.c_int
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self.in_sizes = [fn.nnz_in(i) for i in range(self.n_in)]
        self.out_sizes = [fn.nnz_out(j) for j in range(self.n_out)]
        self.name = name

    def _run(self, initial: np.ndarray | None, inputs: Sequence, n: int,
             with_initial: bool = False) -> list:
        Int = ctypes.c_longlong
        outs = [np.empty((n, k)) for k in self.out_sizes]
        ptrs = [o.ctypes.data for o in outs]
        if with_initial:  # the states from row 1 of an (n + 1)-row array, row 0 the first
            outs[0] = np.empty((n + 1, self.out_sizes[0]))
            outs[0][0] = initial
            ptrs[0] = outs[0].ctypes.data + outs[0].strides[0]
        arrays = list(inputs) if initial is None else [initial, *inputs]
        in_ptr = (ctypes.c_void_p * self.n_in)(*[a.ctypes.data for a in arrays])
        in_stride = (Int * self.n_in)(*[0 if a.ndim == 1 else a.shape[1] for a in arrays])
        out_ptr = (ctypes.c_void_p * self.n_out)(*ptrs)
        out_stride = (Int * self.n_out)(*self.out_sizes)
        if initial is None:
            flag = self._batch(self._eval, self._work, Int(n), Int(self.n_in), in_ptr, in_stride,
                               Int(self.n_out), out_ptr, out_stride)
        else:
            flag = self.lib.timescale_scan(self._eval, self._work, Int(n),
                                           ctypes.c_void_p(initial.ctypes.data), Int(self.n_in),
                                           in_ptr, in_stride, Int(self.n_out), out_ptr,
                                           out_stride)
        if flag:
            raise CompilationError(f"compiled function {self.name} returned error {flag}")
        return outs

    def __call__(self, inputs: Sequence, n_points: int) -> list:
        """Evaluate on ``n_points`` points.

        Args:
            inputs: per input, a C-contiguous float64 array of shape
                (n_points, size) - or (size,) to use the same value at every point.
        Returns:
            per output, an array (n_points, size).
        """
        return self._run(None, inputs, n_points)

    def scan(self, initial: np.ndarray, inputs: Sequence, n_steps: int,
             with_initial: bool = False) -> list:
        """Run the recurrence ``state, outputs = f(state, inputs_p)`` for ``n_steps`` steps.

        Args:
            initial: the first state (size of input 0).
            inputs: per input 1..n_in-1, a C-contiguous array (n_steps, size) or (size,).
            with_initial: output 0 gets ``initial`` as its first row (n_steps + 1 rows).
        Returns:
            per output, an array (n_steps, size); output 0 holds the states after each step.
        """
        if self.in_sizes[0] != self.out_sizes[0]:
            raise CompilationError(f"{self.name}: state input and output differ in size")
        return self._run(np.ascontiguousarray(initial, dtype=float), inputs, n_steps,
                         with_initial)


_native: dict[int, tuple[Path, ca.Function]] = {}


def native_batch(fn: ca.Function) -> NativeBatch | None:
    """The one-call C batch evaluator of a function returned by
    :func:`~timescale.codegen.compile.compile_functions`, or None for a function that was
    not compiled here (or has sparse inputs/outputs)."""
    entry = _native.get(id(fn))
    if entry is None or entry[1] is not fn:
        return None
    dense = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and all(
        fn.sparsity_out(j).is_dense() for j in range(fn.n_out()))
    return NativeBatch(entry[0], fn) if dense else None


class Evaluator:
    """One way to evaluate a dense CasADi function on numbers: on a batch of points
    (:meth:`batch`) or as a recurrence (:meth:`scan`), through its library's one-call C
    loop where :func:`~timescale.codegen.compile.compile_functions` compiled it, else on
    CasADi's virtual machine (where there is no C compiler: ``compile_functions`` has
    warned once) - the same interface and shapes either way, never None.

    Inputs are per input an array (n, size) or (size,) (the same at every point or step);
    outputs per output an array (n, size).
    """

    def __init__(self, fn: ca.Function) -> None:
        self.function = fn
        self.native = native_batch(fn)

    @property
    def name(self) -> str:
        return self.function.name()

    def batch(self, inputs: Sequence, n_points: int) -> list[np.ndarray]:
        """``fn`` at ``n_points`` points."""
        arrays = [np.ascontiguousarray(a, float) for a in inputs]
        if self.native is not None:
            return self.native(arrays, n_points)
        fn = self.function
        stacked = [ca.DM(a.T) if a.ndim == 2 else ca.DM(np.tile(a[:, None], (1, n_points)))
                   for a in arrays]
        outs = fn.map(n_points).call(stacked)
        return [np.array(o).T.reshape(n_points, -1) for o in outs]

    def scan(self, initial: np.ndarray, inputs: Sequence, n_steps: int,
             with_initial: bool = False) -> list[np.ndarray]:
        """The recurrence ``state, outputs = fn(state, inputs_k)`` for ``n_steps`` steps
        (see :meth:`NativeBatch.scan`)."""
        arrays = [np.ascontiguousarray(a, float) for a in inputs]
        initial = np.ascontiguousarray(initial, float).reshape(-1)
        if self.native is not None:
            return self.native.scan(initial, arrays, n_steps, with_initial=with_initial)
        fn, state, rows = self.function, initial, []
        for k in range(n_steps):
            outs = fn.call([ca.DM(state), *(ca.DM(a[k] if a.ndim == 2 else a)
                                            for a in arrays)])
            outs = [np.array(o).reshape(-1) for o in outs]
            state = outs[0]
            rows.append(outs)
        result = [np.array([r[j] for r in rows]).reshape(n_steps, -1)
                  for j in range(fn.n_out())]
        if with_initial:
            result[0] = np.vstack([initial[None, :], result[0]])
        return result
