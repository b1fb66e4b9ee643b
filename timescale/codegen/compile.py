"""CasADi functions to generated C, compiled, cached on disk, loaded back.

:func:`compile_functions` writes C for one or more ``casadi.Function`` objects
(``Function.generate`` through a ``CodeGenerator``), builds a shared library
with the system C compiler and loads each function with ``casadi.external``.

The library is cached under :func:`cache_dir`, keyed by a SHA-256 of the
serialised functions, the CasADi version, the compiler and its flags, so a
second run (or a second process) loads it without compiling.  Concurrent
compilations of the same key are serialised by a file lock; the library is
written under a temporary name, flushed, made 0600, its SHA-256 recorded, and
renamed into place, and it is checked against that record before it is loaded
(:mod:`.cache`: a truncated or changed library is built again, never loaded).
Compiling prints one line on stderr (what, and that it is cached afterwards),
and its elapsed time when it takes more than a few seconds.

Without a C compiler the functions are returned as they are (CasADi's virtual
machine) with one warning.
"""

from __future__ import annotations

import ctypes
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

from ..errors import CompilationError, TimescaleError
from . import cache, patches
from .cache import stats
from .native import _BATCH_C, _native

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

#: Part of every key: the layout of the cache's files (2: a library with its recorded
#: SHA-256, :mod:`.cache`), so that no library of another layout is ever looked at.
CACHE_LAYOUT = "2"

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
    write to it, and this user can write to it.  A library there runs as this user, so a
    shared or world-writable folder (where anyone could plant a ``.so`` under the name
    timescale will load) is not used, nor one this user cannot write to (mode 0500): it
    gets one warning, and a private folder of this user's is used instead (a clean error,
    exit 2, if that one is not fit either)."""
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
    mode = oct(st.st_mode & 0o777)
    if st.st_uid != os.getuid():
        why = f"another user's: a library planted there would run as you (owner {st.st_uid})"
    elif st.st_mode & 0o022:
        why = f"writable by others: a library planted there would run as you (mode {mode})"
    elif not os.access(folder, os.W_OK | os.X_OK):
        why = f"not writable by you: no library can be built there (mode {mode})"
    else:
        return folder
    fallback = Path(os.path.expanduser("~")) / ".cache" / f"timescale-private-{os.getuid()}"
    if Path(folder).resolve() == fallback.resolve():
        raise TimescaleError(f"cache folder {str(folder)!r} is {why}",
                             hint="chmod 700 it, or set TIMESCALE_CACHE_DIR to a folder "
                             "of yours")
    if str(folder) not in _warned_folders:
        _warned_folders.add(str(folder))
        warnings.warn(f"cache folder {str(folder)!r} is {why}; timescale builds and loads "
                      f"its libraries in {str(fallback)!r} instead", RuntimeWarning,
                      stacklevel=3)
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


def library_key(functions: Sequence[ca.Function], compiler: str, flags: Sequence[str]) -> str:
    """SHA-256 of the functions' serialisation, CasADi's version, compiler, flags, CPU and
    the source patches."""
    h = hashlib.sha256(CACHE_LAYOUT.encode())
    h.update(ca.__version__.encode())
    h.update(repr(patches.SOURCE_PATCHES).encode())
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

    built, loaded = cache.load_checked(lib, build, lambda: ctypes.CDLL(str(lib)),
                                       Path(source).name)
    if not built:
        stats["loaded_from_cache"] += 1
    return loaded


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

    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    what = name if names == [name] else f"{name} ({shown})"
    built, loaded = cache.load_checked(lib, make, lambda: [ca.external(n, str(lib))
                                                           for n in names], what)
    if not built:
        stats["loaded_from_cache"] += 1
    for ext in loaded:
        _native[id(ext)] = (lib, ext)
    return loaded


#: compiled externals -> library, so that :func:`native_batch` can find the C loop.
def compile_function(fn: ca.Function, *, directory: str | Path | None = None) -> ca.Function:
    """Compile one function (see :func:`compile_functions`)."""
    return compile_functions([fn], fn.name(), directory=directory)[0]


def _build(functions: list[ca.Function], lib: Path, compiler: str, flags: list[str],
           key: str) -> None:
    # (in the cache folder, named as the library's partial files: a killed build's is
    # removed by the next build, see cache.clean_stale)
    with tempfile.TemporaryDirectory(dir=lib.parent, prefix=f".{lib.name}.{os.getpid()}.",
                                     suffix=".tmp") as tmp:
        cname = f"ts_{key[:20]}.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        for fn in functions:
            gen.add(fn)
        gen.generate(tmp + os.sep)
        source = Path(tmp) / cname
        source.write_text(patches.patch_source(source.read_text()))
        batch_c = os.path.join(tmp, "timescale_batch.c")
        with open(batch_c, "w") as fh:
            fh.write(_BATCH_C)
        _link([os.path.join(tmp, cname), batch_c], lib, compiler, flags,
              ", ".join(f.name() for f in functions))


def _link(sources: list[str], lib: Path, compiler: str, flags: list[str], what: str) -> None:
    """Compile ``sources`` into the shared library ``lib``: into a partial file first,
    installed when done (flushed, 0600, its hash recorded: :func:`.cache.install`);
    retried without :data:`_OPTIONAL_CFLAGS` when the compiler refuses (an older
    compiler, another CPU)."""
    partial = cache.partial_name(lib)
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
    cache.install(partial, lib)
