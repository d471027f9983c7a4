"""The package's layers: every module imports only from its own layer or the ones below (README, "Layout").

Imports inside functions count too (the lazy ones of the optional extras), so a
module cannot reach up by importing late.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "evac2d"

LAYERS = [
    {"errors", "actions", "shipped", "atomic", "workers"},
    {"maps"},
    {"geometry", "mapgen"},
    {"config"},
    {"humans", "buildings"},
    {"engines"},
    {"rewards", "validation", "viz.render", "viz.video"},
    {"guides"},
    {"envs"},
    {"eval"},
    {"training", "viz"},
    {"experiments", "benchmarks"},
    {"cli"},
]
"""Bottom first: core data, engines, rewards and the frames of a snapshot (an env's ``render()`` draws them), the
scripted guides, envs, evaluation, training and the rest of the viewing (recording episodes, plots), the paper's
experiments and benchmarks, the command. An entry is a part of the package (``"engines"``) or one module of a part
(``"viz.render"``); a module belongs to the longest entry its dotted name starts with."""


ENTRIES = {entry: index for index, layer in enumerate(LAYERS) for entry in layer}


def layer_of(dotted: str) -> int:
    """The layer of a module below ``evac2d`` (``"engines.grid"``), by the longest entry it starts with."""
    pieces = dotted.split(".")
    for n in range(len(pieces), 0, -1):
        entry = ".".join(pieces[:n])
        if entry in ENTRIES:
            return ENTRIES[entry]
    raise AssertionError(f"evac2d.{dotted} is in no layer of tests/test_layers.py: add it to LAYERS")


def dotted_name(module: Path) -> str:
    """``"envs.pettingzoo"`` for ``evac2d/envs/pettingzoo.py``."""
    parts = list(module.relative_to(PACKAGE).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, where: str = "<source>") -> set[tuple[str, int]]:
    """``(dotted name below evac2d, line)`` of everything of evac2d a module's source imports, at any depth.

    ``from evac2d.viz import render`` counts as ``viz.render``, ``from evac2d.eval.policies import Policy`` as
    ``eval.policies.Policy`` (whose longest entry is ``eval``); ``import evac2d`` alone counts as nothing.

    Raises:
        AssertionError: A relative import or ``from evac2d import *``, which this check cannot place.
    """
    found = set()
    for node in ast.walk(ast.parse(source, where)):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{where}, line {node.lineno}: a relative import; write evac2d.<module>"
            names = [f"{node.module}.{alias.name}" for alias in node.names]
            assert not (node.module == "evac2d" and "evac2d.*" in names), f"{where}, line {node.lineno}: import *"
        for name in names:
            pieces = name.split(".")
            if pieces[0] == "evac2d" and len(pieces) > 1:
                found.add((".".join(pieces[1:]), node.lineno))
    return found


def upward_imports(module: str, source: str, ceiling: int | None = None) -> list[str]:
    """The imports of ``source`` (module ``module``, dotted below evac2d) from a layer above ``ceiling``.

    ``ceiling`` defaults to the module's own layer.
    """
    top = layer_of(module) if ceiling is None else ceiling
    return sorted(f"line {line}: evac2d.{name}" for name, line in imported_modules(source, module)
                  if layer_of(name) > top)


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


def test_the_layers_name_every_module_of_the_package() -> None:
    names = {dotted_name(m) for m in MODULES}
    assert {"guides.scripted", "envs.observations", "eval.policies", "engines.grid", "cli"} <= names
    for name in names:
        layer_of(name)
    assert layer_of("viz.render") < layer_of("envs") < layer_of("viz.recording")


def test_an_import_from_a_layer_above_is_found_also_inside_a_function() -> None:
    source = (
        "import numpy\n"
        "from evac2d.maps import GridMap\n"
        "from evac2d.viz import render\n"
        "def late():\n"
        "    from evac2d.eval.policies import load_policy\n"
        "    import evac2d.training.card\n"
        "    from evac2d import cli\n"
    )
    assert upward_imports("envs.pettingzoo", source) == [
        "line 5: evac2d.eval.policies.load_policy", "line 6: evac2d.training.card", "line 7: evac2d.cli"]
    assert upward_imports("cli", source) == []
    with pytest.raises(AssertionError, match="relative import"):
        imported_modules("from ..eval import policies\n")


@pytest.mark.parametrize("module", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_module_imports_nothing_from_a_layer_above_its_own(module: Path) -> None:
    upward = upward_imports(dotted_name(module), module.read_text(encoding="utf-8"))
    assert not upward, f"{module.relative_to(PACKAGE)} reaches up: {', '.join(upward)}"


PACKAGES = sorted(p for p in PACKAGE.rglob("__init__.py") if p.parent != PACKAGE)


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_package_init_imports_nothing_above_its_lowest_module(package: Path) -> None:
    """Importing ``evac2d.viz.render`` runs ``viz/__init__.py`` first: it must not reach above ``viz.render``."""
    lowest = min(layer_of(dotted_name(m)) for m in package.parent.rglob("*.py"))
    upward = upward_imports(dotted_name(package), package.read_text(encoding="utf-8"), ceiling=lowest)
    assert not upward, f"{package.relative_to(PACKAGE)} reaches above its lowest module: {', '.join(upward)}"
