"""The package's layout is its pipeline (docs/architecture.md): every module imports only
from its own package and the stages before its own (the base modules from each other).
The test reads every import of every module (those inside functions too) from its
source."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "timescale"

#: the stages in pipeline order; a stage may import the ones before it (peers on one
#: line may not import each other)
LAYERS = [
    {"errors", "tolerances", "bounds", "data", "progress"},   # base
    {"codegen"},
    {"robot", "path"},
    {"projection"},
    {"planning"},
    {"online"},
    {"simulation"},
    {"sweeps", "export"},
    {"app"},
]
#: "none over about 400 lines" (issue 11): a module past this is doing two jobs
MAX_LINES = 450
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


def _stage(parts: list[str]) -> str:
    """The stage of the module ``timescale.<parts>``: its subpackage, or the module."""
    return parts[0]


def _imports(file: Path) -> list[tuple[int, list[str]]]:
    """(line, target parts under timescale) of every timescale import in ``file``."""
    here = list(file.relative_to(ROOT).with_suffix("").parts)
    package = here[:-1]
    out = []
    for node in ast.walk(ast.parse(file.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                if node.level - 1 > len(package):
                    raise AssertionError(f"{file}:{node.lineno}: import above the package")
                mod = base + (node.module.split(".") if node.module else [])
            elif node.module and node.module.split(".")[0] == "timescale":
                mod = node.module.split(".")[1:]
            else:
                continue
            targets = [mod + [a.name] if not node.module or not mod else mod
                       for a in node.names]
            for t in targets:
                if t:
                    out.append((node.lineno, t))
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "timescale" and len(parts) > 1:
                    out.append((node.lineno, parts[1:]))
    return out


def test_every_import_follows_the_pipeline():
    bad = []
    stages = set()
    for file in sorted(ROOT.rglob("*.py")):
        parts = list(file.relative_to(ROOT).with_suffix("").parts)
        if parts in (["__init__"], ["__main__"]):
            continue
        source = _stage(parts)
        stages.add(source)
        assert source in LAYER, f"{file}: stage {source!r} is not in docs/architecture.md"
        for line, target in _imports(file):
            if target == ["__version__"]:
                continue
            dest = _stage(target)
            assert dest in LAYER, f"{file}:{line}: unknown stage {dest!r}"
            allowed = (LAYER[dest] == 0 if LAYER[source] == 0 else
                       dest == source or LAYER[dest] < LAYER[source])
            if not allowed:
                bad.append(f"{file.relative_to(ROOT)}:{line} imports {'.'.join(target)} "
                           f"({dest}, stage {LAYER[dest]}) from stage {LAYER[source]}")
    assert not bad, "\n".join(bad)
    assert stages == set(LAYER), set(LAYER) ^ stages


def test_no_module_is_left_in_a_flat_folder_or_too_long():
    """Every module but the base ones and the projection sits in a stage's package, with
    a docstring saying what it holds; none is much over 400 lines."""
    for file in ROOT.rglob("*.py"):
        rel = file.relative_to(ROOT)
        if len(rel.parts) == 1:
            assert rel.stem in {"__init__", "__main__", "projection"} | LAYERS[0], rel
        text = file.read_text()
        assert ast.get_docstring(ast.parse(text)), f"{rel}: no docstring"
        assert text.count("\n") <= MAX_LINES, f"{rel}: {text.count(chr(10))} lines"
