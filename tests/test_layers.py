"""The house's layers (docs/ARCHITECTURE.md, "Where things are"): a module imports only
from its own layer or below, at module level and inside functions alike. The one
documented exception is the catalogue's scene module, which runs the engine for an
estimated reference or an image (function-level, one way)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "mcqcl"

LAYERS = [
    {"errors", "aliases", "safeyaml", "csource", "host"},
    {"results"},
    {"catalog"},
    {"codegen", "device", "engine", "limits"},
    {"api", "qmc", "integrate", "quality", "koksma_hlawka", "cone", "consistency"},
    {"analysis"},
    {"study"},
    {"report"},
    {"execute"},
    {"cli", "__init__", "__main__"},
]
"""From the bottom: each name is a top-level module or package of mcqcl."""

EXCEPTIONS = {("catalog.scene", "codegen"), ("catalog.scene", "device"),
              ("catalog.scene", "engine")}
"""(module, what it may import although it sits below): the documented one-way edges."""


def layer_of(name: str) -> int:
    head = name.split(".")[0]
    for i, group in enumerate(LAYERS):
        if head in group:
            return i
    raise AssertionError(f"mcqcl.{name} is in no layer: add it to LAYERS (and to the "
                         "module map of docs/ARCHITECTURE.md)")


def modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts == ["__init__"]:
            yield "__init__", [], path
        elif parts[-1] == "__init__":
            yield ".".join(parts[:-1]), parts[:-1], path
        else:
            yield ".".join(parts), parts[:-1], path


def imports(path: Path, package: list[str]):
    """The mcqcl modules (relative to mcqcl) that a file imports, anywhere in it."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
            elif node.module and node.module.split(".")[0] == "mcqcl":
                base, node_module = [], node.module.split(".", 1)[1:]
                target = base + (node_module[0].split(".") if node_module else [])
                yield from _targets(target, node)
                continue
            else:
                continue
            target = base + (node.module.split(".") if node.module else [])
            yield from _targets(target, node)


def _targets(target: list[str], node: ast.ImportFrom):
    if target:
        yield ".".join(target)
    else:  # from . import a, b (at the top of the package)
        for alias in node.names:
            yield alias.name


MODULES = list(modules())


@pytest.mark.parametrize("name, package, path", MODULES, ids=[m[0] for m in MODULES])
def test_imports_only_from_its_layer_or_below(name, package, path):
    mine = layer_of(name)
    bad = []
    for target in imports(path, package):
        if target.split(".")[0] in ("__version__",):
            continue
        if layer_of(target) > mine and (name, target.split(".")[0]) not in EXCEPTIONS:
            bad.append(target)
    assert not bad, (f"mcqcl.{name} (layer {mine}) imports {sorted(set(bad))} from above; "
                     "move the code or the dependency (docs/ARCHITECTURE.md)")


def test_every_module_has_a_layer():
    for name, _, _ in MODULES:
        layer_of(name)
