"""CasADi functions to generated C, compiled, cached on disk, loaded back.

:func:`compile_functions` writes C for one or more ``casadi.Function`` objects
(``Function.generate`` through a ``CodeGenerator``), builds a shared library
with the system C compiler and loads each function with ``casadi.external``.

The library is cached under :func:`cache_dir`, keyed by a SHA-256 of the
serialised functions, the CasADi version, the compiler and its flags, so a
second run (or a second process) loads it without compiling.  Concurrent
compilations of the same key are serialised by a file lock, and the library
is written under a temporary name and renamed into place, so a reader never
sees a half-written file.

Without a C compiler the functions are returned as they are (CasADi's virtual
machine) with one warning.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import CompilationError, TimescaleError

#: Compiler flags; override with the environment variable TIMESCALE_CFLAGS.
#: ``-march=native`` (vector units, fused multiply-add) makes the closed-loop step
#: about 35 % faster; libraries built with it are keyed to this CPU (see
#: :func:`cpu_signature`).
#: ``-fno-semantic-interposition`` lets the compiler inline CasADi's helpers
#: (``casadi_sq``, ``casadi_fmin``, ...), which ``-fPIC`` alone keeps as calls: a call
#: in the generated straight-line code spills every live floating-point register.
#:
#: The others keep more of the panda closed-loop step's ~22 000 instructions of
#: straight-line code in registers (together about 10 % of its time with GCC 12 on this
#: project's machine; see the commit that added them):
#:
#: * ``-fno-math-errno``: ``sqrt`` is one instruction, without the call that sets
#:   ``errno`` for a negative argument (nothing reads ``errno``; the result, NaN, is the
#:   same); ``-fno-trapping-math``: comparisons and selects (``if_else``, ``fmin``,
#:   ``fmax``) are compiled as if no floating-point exception trapped, which none does
#:   (traps are off).  Neither changes a result (the panda rollout is bit for bit the
#:   same); NaN, inf and -0 are computed as before;
#: * ``--param=max-inline-insns-auto=1000``: the path's and the profile's lookups
#:   (CasADi's interpolant functions, four per RK4 stage) inlined, not called (fused
#:   multiply-adds across them: a rounding-level change);
#: * ``-fno-gcse``: no global common-subexpression pass, which in this code mostly
#:   hoists constants into registers and makes the allocator spill others.
#:
#: A compiler that refuses one of :data:`_OPTIONAL_CFLAGS` is retried without them.
DEFAULT_CFLAGS = ("-O3", "-march=native", "-fno-semantic-interposition", "-fno-math-errno",
                  "-fno-trapping-math", "-fno-gcse", "--param=max-inline-insns-auto=1000",
                  "-fPIC", "-shared")
#: flags a build is retried without when it fails (an older compiler, another CPU)
_OPTIONAL_CFLAGS = ("-march=native", "-fno-semantic-interposition", "-fno-gcse",
                    "--param=max-inline-insns-auto=1000")

#: Counts of what this process did, for tests and reports.
stats = {"compiled": 0, "loaded_from_cache": 0, "virtual_machine": 0}

_warned_no_compiler = False


def c_identifier(name: str) -> str:
    """A C identifier made from a name (generated functions are named after robots, paths)."""
    import re

    out = re.sub(r"_+", "_", "".join(ch if ch.isalnum() else "_" for ch in name)).strip("_")
    return out if out and not out[0].isdigit() else f"f_{out}"  # CasADi: no "__", a letter first


def cache_dir() -> Path:
    """The cache folder: ``$TIMESCALE_CACHE_DIR``, else ``$XDG_CACHE_HOME/timescale``,
    else ``~/.cache/timescale``."""
    env = os.environ.get("TIMESCALE_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "timescale"


_warned_folders: set[str] = set()


def private_folder(directory: str | Path | None = None) -> Path:
    """The folder to build and load libraries in: ``directory`` (default
    :func:`cache_dir`), created private (0700), if this user owns it and no one else can
    write to it.  A library there runs as this user, so a shared or world-writable folder
    (where anyone could plant a ``.so`` under the name timescale will load) is not used:
    it gets one warning, and a private folder of this user's is used instead."""
    folder = Path(directory) if directory is not None else cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = folder.stat()
    except OSError as exc:
        what = ("it is a file, not a folder" if folder.is_file()
                else f"cannot create it: {exc.strerror}")
        raise TimescaleError(f"cache folder {str(folder)!r} (TIMESCALE_CACHE_DIR or "
                             f"cache_dir): {what}", hint="set TIMESCALE_CACHE_DIR to a folder "
                             "of yours") from exc
    if st.st_uid == os.getuid() and not st.st_mode & 0o022:
        return folder
    fallback = Path(os.path.expanduser("~")) / ".cache" / f"timescale-private-{os.getuid()}"
    if str(folder) not in _warned_folders:
        _warned_folders.add(str(folder))
        who = "another user's" if st.st_uid != os.getuid() else "writable by others"
        warnings.warn(f"cache folder {str(folder)!r} is {who}: a library planted there would "
                      f"run as you; timescale builds and loads its libraries in "
                      f"{str(fallback)!r} instead", RuntimeWarning, stacklevel=3)
    if Path(folder).resolve() == fallback.resolve():
        raise CompilationError(f"cache folder {str(folder)!r} is not private (mode "
                               f"{oct(st.st_mode & 0o777)}, owner {st.st_uid})",
                               hint="chmod 700 it, or set TIMESCALE_CACHE_DIR to a folder "
                               "of yours")
    return private_folder(fallback)


def c_compiler() -> str | None:
    """The C compiler: ``$CC`` if set, else the first of cc, gcc, clang on PATH."""
    env = os.environ.get("CC")
    if env:
        return shutil.which(env)
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _cflags() -> list[str]:
    env = os.environ.get("TIMESCALE_CFLAGS")
    flags = env.split() if env else list(DEFAULT_CFLAGS)
    for required in ("-fPIC", "-shared"):
        if required not in flags:
            flags.append(required)
    return flags


@lru_cache(maxsize=1)
def cpu_signature() -> str:
    """The CPU's model and feature flags (Linux), else the machine type: part of the cache
    key, so a library built with ``-march=native`` is never loaded on another CPU."""
    import platform

    try:
        with open("/proc/cpuinfo") as fh:
            lines = [ln for ln in fh if ln.startswith(("model name", "flags", "Features"))]
        text = "".join(sorted(set(lines)))
    except OSError:
        text = ""
    return hashlib.sha256((platform.machine() + text).encode()).hexdigest()[:16]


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


def library_key(functions: Sequence[ca.Function], compiler: str, flags: Sequence[str]) -> str:
    """SHA-256 of the functions' serialisation, CasADi's version, compiler, flags, CPU and
    the source patches."""
    h = hashlib.sha256()
    h.update(ca.__version__.encode())
    h.update(repr(SOURCE_PATCHES).encode())
    h.update(cpu_signature().encode())
    h.update(compiler.encode())
    h.update(" ".join(flags).encode())
    for fn in functions:
        h.update(fn.name().encode())
        h.update(fn.serialize().encode())
    return h.hexdigest()


#: C source added to every library: one loop that evaluates a generated function
#: on N points of contiguous buffers, so a batch costs one call from Python
#: and no per-element conversion between numpy and CasADi matrices.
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
    column-major order.  Built by :func:`compile_functions`.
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


def compile_functions(
    functions: Sequence[ca.Function],
    name: str = "timescale",
    *,
    directory: str | Path | None = None,
) -> list[ca.Function]:
    """Compile ``functions`` into one shared library and load them back.

    Args:
        functions: CasADi functions (SX or MX), with distinct names.
        name: stem of the library file (letters, digits, ``_``).
        directory: cache folder (default :func:`cache_dir`).

    Returns:
        The loaded functions, in order; without a C compiler, the inputs themselves.
    """
    global _warned_no_compiler
    functions = list(functions)
    names = [f.name() for f in functions]
    if len(set(names)) != len(names):
        raise CompilationError(f"functions to compile must have distinct names, got {names}")
    compiler = c_compiler()
    if compiler is None:
        if not _warned_no_compiler:
            warnings.warn(
                "no C compiler found (set CC or install gcc): timescale runs its CasADi "
                "functions in CasADi's virtual machine, which is several times slower",
                RuntimeWarning, stacklevel=2)
            _warned_no_compiler = True
        stats["virtual_machine"] += len(functions)
        return functions
    flags = _cflags()
    key = library_key(functions, compiler, flags)
    return _load(lambda: functions, names, name, key, compiler, flags, directory)


def compile_recipe(build: Callable[[], Sequence[ca.Function]], names: Sequence[str],
                   name: str, recipe: str, *, directory: str | Path | None = None
                   ) -> list[ca.Function]:
    """:func:`compile_functions` of ``build()``, keyed by ``recipe`` instead of by the
    functions' serialisation, so that a library already on disk is loaded without
    building its graphs (hundreds of milliseconds for the planner's).

    ``recipe`` must determine what ``build`` returns - e.g. the hash of the source that
    builds the functions and every parameter it reads (:func:`source_hash`); ``names``:
    the functions' names, in order.
    """
    compiler = c_compiler()
    if compiler is None:
        return compile_functions(build(), name, directory=directory)
    flags = _cflags()
    h = hashlib.sha256(library_key([], compiler, flags).encode())
    h.update(recipe.encode())
    h.update(" ".join(names).encode())
    return _load(build, list(names), name, "r" + h.hexdigest(), compiler, flags, directory)


def compile_c(source: Path, extra_flags: Sequence[str] = (), *,
              directory: str | Path | None = None) -> ctypes.CDLL | None:
    """A hand-written C file compiled into a shared library (cached by its text, the
    compiler, the flags and the CPU, built by one process at a time) and loaded; None
    without a C compiler (the caller falls back to its numpy twin)."""
    compiler = c_compiler()
    if compiler is None:
        return None
    flags = [*_cflags(), *extra_flags]
    text = Path(source).read_bytes()
    key = hashlib.sha256(library_key([], compiler, flags).encode() + text).hexdigest()
    lib = private_folder(directory) / f"{Path(source).stem}_{key[:20]}.so"

    def build() -> None:
        _link([str(source)], lib, compiler, flags, str(source))

    _build_once(lib, build)
    return ctypes.CDLL(str(lib))


def _foreign(file: Path) -> bool:
    """Whether ``file`` is not this user's own, or others may write to it."""
    st = file.stat()
    return st.st_uid != os.getuid() or bool(st.st_mode & 0o022)


def _build_once(lib: Path, build: Callable[[], None]) -> bool:
    """Run ``build`` (which puts ``lib`` in place) unless ``lib`` exists, one process at a
    time: a lock file beside it, removed afterwards (a process that waited on it then
    finds the library; none is left behind).  Returns whether this process built it."""
    if lib.exists() and _foreign(lib):
        warnings.warn(f"library {str(lib)!r} is another user's or writable by others: it is "
                      "not loaded, and built again", RuntimeWarning, stacklevel=3)
        lib.unlink()
    if lib.exists():
        return False
    lock_path = lib.with_name(f"{lib.name}.lock")
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if lib.exists():
                return False
            build()
            stats["compiled"] += 1
            return True
        finally:
            lock_path.unlink(missing_ok=True)


def source_hash(*modules: Any) -> str:
    """SHA-256 of the source files of ``modules`` (for :func:`compile_recipe`)."""
    h = hashlib.sha256()
    for module in modules:
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()


def _load(build, names: list[str], name: str, key: str, compiler: str, flags: list[str],
          directory) -> list[ca.Function]:
    """The library ``name_key`` from the cache folder, built from ``build()`` first if it
    is not there (one process at a time), and its functions ``names``."""
    lib = private_folder(directory) / f"{name}_{key[:20]}.so"

    def make() -> None:
        functions = list(build())
        built = [f.name() for f in functions]
        if built != names:
            raise CompilationError(f"library {name}: built {built}, expected {names}")
        _build(functions, lib, compiler, flags, key)

    if not _build_once(lib, make):
        stats["loaded_from_cache"] += 1
    loaded = [ca.external(n, str(lib)) for n in names]
    for ext in loaded:
        _native[id(ext)] = (lib, ext)
    return loaded


#: compiled externals -> library, so that :func:`native_batch` can find the C loop.
_native: dict[int, tuple[Path, ca.Function]] = {}


def native_batch(fn: ca.Function) -> NativeBatch | None:
    """The one-call C batch evaluator of a function returned by :func:`compile_functions`,
    or None for a function that was not compiled here (or has sparse inputs/outputs)."""
    entry = _native.get(id(fn))
    if entry is None or entry[1] is not fn:
        return None
    dense = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and all(
        fn.sparsity_out(j).is_dense() for j in range(fn.n_out()))
    return NativeBatch(entry[0], fn) if dense else None


class Evaluator:
    """One way to evaluate a dense CasADi function on numbers: on a batch of points
    (:meth:`batch`) or as a recurrence (:meth:`scan`), through its library's one-call C
    loop where :func:`compile_functions` compiled it, else on CasADi's virtual machine
    (where there is no C compiler: :func:`compile_functions` has warned once) - the same
    interface and shapes either way, never None.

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


def compile_function(fn: ca.Function, *, directory: str | Path | None = None) -> ca.Function:
    """Compile one function (see :func:`compile_functions`)."""
    return compile_functions([fn], fn.name(), directory=directory)[0]


def _build(functions: list[ca.Function], lib: Path, compiler: str, flags: list[str],
           key: str) -> None:
    with tempfile.TemporaryDirectory(prefix="timescale_cg_") as tmp:
        cname = f"ts_{key[:20]}.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        for fn in functions:
            gen.add(fn)
        gen.generate(tmp + os.sep)
        source = Path(tmp) / cname
        source.write_text(patch_source(source.read_text()))
        batch_c = os.path.join(tmp, "timescale_batch.c")
        with open(batch_c, "w") as fh:
            fh.write(_BATCH_C)
        _link([os.path.join(tmp, cname), batch_c], lib, compiler, flags,
              ", ".join(f.name() for f in functions))


def _link(sources: list[str], lib: Path, compiler: str, flags: list[str], what: str) -> None:
    """Compile ``sources`` into the shared library ``lib``: into a partial file first,
    moved into place when done; retried without :data:`_OPTIONAL_CFLAGS` when the
    compiler refuses (an older compiler, another CPU)."""
    partial = lib.with_name(f".{lib.name}.{os.getpid()}.tmp")
    cmd = [compiler, *flags, *sources, "-o", str(partial), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    optional = [f for f in _OPTIONAL_CFLAGS if f in cmd]
    if result.returncode != 0 and optional:
        cmd = [f for f in cmd if f not in optional]
        result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        partial.unlink(missing_ok=True)
        tail = "\n".join(result.stderr.strip().splitlines()[-5:])
        raise CompilationError(f"compiling {what} with {compiler} failed "
                               f"(exit {result.returncode}): {tail}")
    os.replace(partial, lib)
