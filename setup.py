"""Builds the planner core (timescale/planning/core.h and its *_kernel.c files) into one
shared library inside the package, ``timescale/planning/_core*.so``, which
``timescale.planning.core`` loads with ctypes.  Everything else is in pyproject.toml.

A C compiler is required: without one the install stops here with a message that says
so (the robot- and path-specific code is compiled at run time with the same compiler).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
PLANNING = Path("timescale") / "planning"
#: the core's sources (the order does not matter: one translation unit each)
SOURCES = sorted(str(p.relative_to(HERE)) for p in (HERE / PLANNING).glob("*_kernel.c"))

INSTALL_ONE = (
    "Install one and run pip again: on Debian/Ubuntu 'apt install gcc', on Fedora "
    "'dnf install gcc', on macOS 'xcode-select --install'; or point the CC environment "
    "variable at a compiler.")
NO_COMPILER = ("timescale needs a C compiler to build its planner core ({what}), and none "
               "was found ({detail}). " + INSTALL_ONE)
BUILD_FAILED = ("timescale needs a working C compiler to build its planner core ({what}): "
                "{detail}. " + INSTALL_ONE)


class BuildCore(build_ext):
    """build_ext for a plain C library loaded by ctypes: a clear error without a compiler,
    and no Python module init symbol asked for (the library is not imported)."""

    def build_extensions(self) -> None:
        compiler = getattr(self.compiler, "compiler_so", None)
        if compiler and shutil.which(compiler[0]) is None:
            sys.exit("error: " + NO_COMPILER.format(
                what=", ".join(Path(s).name for s in SOURCES),
                detail=f"{compiler[0]!r} is not on PATH"))
        try:
            super().build_extensions()
        except Exception as exc:   # a compiler that is there but cannot build C
            sys.exit("error: " + BUILD_FAILED.format(
                what=", ".join(Path(s).name for s in SOURCES),
                detail=f"building them with {compiler[0] if compiler else 'cc'!r} failed "
                       f"({exc})"))

    def get_export_symbols(self, ext: Extension) -> list[str]:
        return []


setup(
    ext_modules=[Extension(
        "timescale.planning._core", sources=SOURCES, include_dirs=[str(PLANNING)],
        depends=[str(PLANNING / "core.h")],
        # no fused multiply-adds (the same numbers on every machine the wheel runs on),
        # no -march=native (a wheel runs on other CPUs than the one that built it)
        extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off", "-fno-math-errno"],
        libraries=["m"])],
    cmdclass={"build_ext": BuildCore},
)
