"""The planner core: the one shared library of hand-written C the planner calls (the
maximum velocity curve, the sweeps, the assembly's numbers, the certification), built
from ``core.h`` and the ``*_kernel.c`` files beside it when the package is installed
(``setup.py``), and loaded from the installed package.

:func:`library` loads it once and declares every function of ``core.h`` to ctypes from
the header itself (its structs become :class:`ctypes.Structure` classes in
:data:`STRUCTS`): the header is the one place that says what the functions take.
Robot- and path-specific code (the constraint rows) is CasADi-generated and compiled
per robot at run time (:mod:`timescale.codegen`); nothing here is compiled at run time.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import re
from pathlib import Path

from ..errors import CompilationError

HERE = Path(__file__).resolve().parent
#: the core's header and sources, as ``export-c`` compiles them into its program too
HEADER = "core.h"
SOURCES = ("mvc_kernel.c", "sweep_kernel.c", "assemble_kernel.c", "certify_kernel.c")
#: the library's file name without its extension suffix (setup.py's Extension name)
LIBRARY = "_core"

_SCALARS = {"ts_int": ctypes.c_longlong, "int": ctypes.c_int, "double": ctypes.c_double,
            "void": None}
#: the structs of core.h as ctypes classes (filled by :func:`library`)
STRUCTS: dict[str, type[ctypes.Structure]] = {}
_LIB: list[ctypes.CDLL] = []


def _ctype(base: str, stars: int, where: str):
    """The ctypes type of a C type ``base`` with ``stars`` pointer levels (pointers to
    scalars are addresses, ``c_void_p``; a pointer to a struct of the header is typed)."""
    if stars:
        return ctypes.POINTER(STRUCTS[base]) if base in STRUCTS else ctypes.c_void_p
    if base not in _SCALARS:
        raise CompilationError(f"core.h: {where}: type {base!r} is not one the loader knows "
                               f"({', '.join(_SCALARS)}, or a pointer)")
    return _SCALARS[base]


def _declarator(text: str, where: str) -> tuple[str, str, int]:
    """``const double *name`` -> (base type, name, pointer levels)."""
    m = re.fullmatch(r"\s*(?:const\s+)?(\w+)\s*(\**)\s*(?:const\s+)?(\w+)\s*", text)
    if not m:
        raise CompilationError(f"core.h: {where}: cannot read {text.strip()!r}")
    return m.group(1), m.group(3), len(m.group(2))


def parse_header(text: str) -> tuple[dict, dict]:
    """Structs ``{name: [(field, ctype)]}`` and prototypes ``{name: (restype, argtypes)}``
    of a header on the plain forms ``core.h`` describes."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"^\s*#.*$", " ", text, flags=re.M)
    text = re.sub(r"typedef\s+long\s+long\s+ts_int\s*;", " ", text)
    structs: dict[str, list] = {}
    for body, name in re.findall(r"typedef\s+struct\s*\{(.*?)\}\s*(\w+)\s*;", text, re.S):
        fields = []
        for group in filter(str.strip, body.split(";")):
            base, first, stars = _declarator(group.split(",")[0], name)
            names = [(first, stars)] + [
                (m.group(2), len(m.group(1))) for m in
                (re.fullmatch(r"\s*(\**)\s*(\w+)\s*", d) for d in group.split(",")[1:])]
            fields += [(n, _ctype(base, k, name)) for n, k in names]
        structs[name] = fields
        STRUCTS.setdefault(name, type(name, (ctypes.Structure,), {"_fields_": fields}))
    text = re.sub(r"typedef\s+struct\s*\{.*?\}\s*\w+\s*;", " ", text, flags=re.S)
    protos = {}
    for ret, stars, name, params in re.findall(r"(\w+)\s*(\**)\s*(ts_\w+)\s*\(([^)]*)\)\s*;",
                                               text):
        args = []
        for param in ([] if params.strip() in ("", "void") else params.split(",")):
            base, _, k = _declarator(param, name)
            args.append(_ctype(base, k, name))
        protos[name] = (_ctype(ret, len(stars), name), args)
    return structs, protos


def library_path() -> Path:
    """The built library in the installed package (its name carries Python's extension
    suffix, as setuptools names it)."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = HERE / (LIBRARY + suffix)
        if path.is_file():
            return path
    raise CompilationError(
        f"timescale's planner core ({LIBRARY}*.so, built from {HEADER} and "
        f"{', '.join(SOURCES)}) is missing from {HERE}: the package was not installed by pip "
        "or its build was skipped. Reinstall it with 'pip install .' (a C compiler is "
        "required); a source checkout run in place needs 'python setup.py build_ext "
        "--inplace'")


def library() -> ctypes.CDLL:
    """The core library, loaded once, every function of ``core.h`` declared."""
    if not _LIB:
        lib = ctypes.CDLL(str(library_path()))
        _, protos = parse_header((HERE / HEADER).read_text())
        for name, (restype, argtypes) in protos.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = restype, argtypes
        _LIB.append(lib)
    return _LIB[0]


def struct(name: str, **fields) -> ctypes.Structure:
    """An instance of the header's struct ``name``; a numpy array given for a pointer
    field is passed by its address (the caller keeps the array alive while it is used)."""
    library()
    cls = STRUCTS[name]
    kinds = dict(cls._fields_)
    values = {k: (v.ctypes.data if kinds[k] is ctypes.c_void_p and hasattr(v, "ctypes")
                  else v) for k, v in fields.items()}
    return cls(**values)
