"""What ``pip install .`` installs is what the tests test.

* The suite imports the installed package, not the source tree beside it (``pytest``, not
  ``python -m pytest``, which puts the current folder first on ``sys.path``): a file
  missing from the wheel then fails the tests that need it, as it fails for a user.
* The wheel holds every module and every data file of the source tree (the C kernels,
  the TOML and CSV models), and every file name the package's code opens by a literal
  name: ``timescale export-c --algorithm alg3`` once failed for every user because
  ``export/replan.c`` was not in the package data.
* The wheel and the installed package hold the planner core, the shared library built
  from ``planning/core.h`` at install (``setup.py``), where the loader finds it.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import machinery, metadata
from pathlib import Path

import pytest

import timescale

REPO = Path(__file__).resolve().parents[1]
#: suffixes of the files the package reads at run time
RUNTIME_SUFFIXES = (".py", ".c", ".h", ".toml", ".csv", ".urdf")
#: where setuptools puts each source folder in the wheel (pyproject's package-dir)
SOURCE_TO_WHEEL = {"timescale": "timescale", "models": "timescale/models"}


def _installed() -> metadata.Distribution:
    """The distribution pip installed (a source checkout's ``timescale.egg-info``, which
    setuptools leaves beside the sources, has no ``direct_url.json``)."""
    for dist in metadata.distributions(name="timescale"):
        if dist.read_text("direct_url.json") is not None:
            return dist
    pytest.fail("timescale is not installed by pip: run pip install '.[test]' first")


def _editable() -> bool:
    text = _installed().read_text("direct_url.json")
    return bool(json.loads(text).get("dir_info", {}).get("editable"))


def _site() -> Path:
    """The folder the installed package's files are in."""
    return Path(_installed().locate_file("")).resolve()


def _source_files() -> set[str]:
    """Every runtime file of the source tree, by the name it has inside the wheel."""
    out = set()
    for folder, inside in SOURCE_TO_WHEEL.items():
        for file in (REPO / folder).rglob("*"):
            if file.is_file() and file.suffix in RUNTIME_SUFFIXES \
                    and "__pycache__" not in file.parts:
                out.add(f"{inside}/{file.relative_to(REPO / folder).as_posix()}")
    return out


def _literal_file_names() -> set[str]:
    """File names the package's code names in a string literal ("replan.c", ...)."""
    pattern = re.compile(r"""["']([\w.-]+\.(?:c|h|toml|csv|urdf))["']""")
    names = set()
    for file in (REPO / "timescale").rglob("*.py"):
        names.update(pattern.findall(file.read_text()))
    return names


def test_the_suite_imports_the_installed_package():
    if _editable():
        pytest.skip("an editable install: the source tree is what is installed")
    here = Path(timescale.__file__).resolve()
    assert REPO / "timescale" not in here.parents, (
        f"the tests import timescale from the source tree ({here}), not from what pip "
        "installed: run 'pytest' from the repository (not 'python -m pytest', which puts "
        "the current folder first on sys.path)")
    assert here.parent == _site() / "timescale"


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory) -> set[str]:
    out = tmp_path_factory.mktemp("wheel")
    # built from a copy (setuptools writes build/ and *.egg-info beside the sources),
    # with the build backend of this environment (the test extra asks for setuptools
    # as pyproject's build-system does), so no download is needed
    tree = out / "src"
    tree.mkdir()
    for name in ("pyproject.toml", "README.md", "setup.py"):
        shutil.copy(REPO / name, tree / name)
    for name in SOURCE_TO_WHEEL:
        shutil.copytree(REPO / name, tree / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--quiet", "-w", str(out), str(tree)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    (wheel,) = out.glob("timescale-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        return set(zf.namelist())


def test_the_wheel_holds_every_runtime_file_of_the_source_tree(wheel_names):
    expected = _source_files()
    assert "timescale/export/replan.c" in expected       # the one that went missing
    missing = sorted(expected - wheel_names)
    assert not missing, f"files of the source tree missing from the wheel: {missing}"


def _core_library(names) -> list[str]:
    """The planner core's library among ``names`` (its name: the loader's, with one of
    Python's extension suffixes, as setuptools builds it)."""
    from timescale.planning import core

    wanted = {f"timescale/planning/{core.LIBRARY}{s}" for s in machinery.EXTENSION_SUFFIXES}
    return sorted(wanted & set(names))


def test_the_wheel_holds_the_built_planner_core(wheel_names):
    assert _core_library(wheel_names), (
        "the wheel has no planner core library (timescale/planning/_core*.so): setup.py's "
        "extension was not built")


def test_the_installed_package_holds_the_planner_core_the_loader_loads():
    from timescale.planning import core

    site = REPO if _editable() else _site()     # (an editable install builds in place)
    names = [p.relative_to(site).as_posix()
             for p in (site / "timescale" / "planning").glob(f"{core.LIBRARY}*")]
    found = _core_library(names)
    assert found, f"the installed package has no planner core library in {site}"
    assert core.library_path() == (site / found[0]).resolve()
    assert core.library().ts_mvc is not None


def test_every_file_the_code_names_is_in_the_wheel(wheel_names):
    names = _literal_file_names()
    assert {"replan.c", "rls_kernel.c", "sweep_kernel.c"} <= names   # the scan sees them
    in_wheel = {Path(n).name for n in wheel_names if n.startswith("timescale/")}
    source_names = {Path(n).name for n in _source_files()}
    # a name the code opens that is in the source tree must be shipped; names made up
    # at run time (generated C, user files) are not in the source tree at all
    missing = sorted(n for n in names & source_names if n not in in_wheel)
    assert not missing, f"files the package opens by name, missing from the wheel: {missing}"


def test_the_installed_package_holds_every_runtime_file():
    if _editable():
        pytest.skip("an editable install: the source tree is what is installed")
    missing = sorted(n for n in _source_files() if not (_site() / n).is_file())
    assert not missing, f"installed package lacks: {missing}"
