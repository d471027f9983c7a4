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
    {"errors", "actions", "shipped", "atomic"},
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


def imported_modules(module: Path) -> set[tuple[str, int]]:
    """``(dotted name below evac2d, line)`` of everything of evac2d the module imports, at any depth of its code.

    ``from evac2d.viz import render`` counts as ``viz.render``, ``from evac2d.eval.policies import Policy`` as
    ``eval.policies.Policy`` (whose longest entry is ``eval``).
    """
    found = set()
    for node in ast.walk(ast.parse(module.read_text(), str(module))):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{alias.name}" for alias in node.names]
        for name in names:
            pieces = name.split(".")
            if pieces[0] == "evac2d" and len(pieces) > 1:
                found.add((".".join(pieces[1:]), node.lineno))
    return found


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


def test_the_layers_name_every_module_of_the_package() -> None:
    names = {dotted_name(m) for m in MODULES}
    assert {"guides.scripted", "envs.observations", "eval.policies", "engines.grid", "cli"} <= names
    for name in names:
        layer_of(name)
    assert layer_of("viz.render") < layer_of("envs") < layer_of("viz.recording")


@pytest.mark.parametrize("module", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_module_imports_nothing_from_a_layer_above_its_own(module: Path) -> None:
    own = layer_of(dotted_name(module))
    upward = sorted(f"line {line}: evac2d.{name}" for name, line in imported_modules(module)
                    if layer_of(name) > own)
    assert not upward, f"{module.relative_to(PACKAGE)} reaches up: {', '.join(upward)}"
