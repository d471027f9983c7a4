"""The recipe a row is trained from in one run of the experiments: the shipped one, for a mode, maybe shrunk.

``policies/paper/NAME.toml`` is the grid recipe. An experiments run writes
the recipe it trains into its own folder (``DIR/runs/MODE/NAME.toml``, where
``evac2d train`` then puts the policy, card and run folder):

* physics mode: the same recipe with ``mode = "physics"`` and the
  ``paper_ego`` observation (in the physics mode all robots act at once on one
  observation, so with the plain ``paper`` grid the robots sharing one network
  would move as clones; ``policies/physics_baseline_dqn.toml`` does the same);
* ``--quick``: every run shrunk to a smoke test (:data:`QUICK_CHANGES`).

The written text is what the run's hash is taken of (:func:`recipe_hash`):
a row is reused only if its recipe is byte for byte the one it was trained from.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from evac2d.shipped import policies_dir

QUICK_TOTAL_STEPS = 192
QUICK_CHANGES: dict[str, Any] = {
    "total_steps": QUICK_TOTAL_STEPS, "checkpoint_interval": 96, "n_envs": 2,
    "hyperparameters": {"batch_size": 16, "buffer_size": QUICK_TOTAL_STEPS, "learning_starts": 48,
                        "target_update_interval": 48, "policy_kwargs": {"net_arch": [8]}},
}
"""``--quick``: what every recipe changes (``n_envs`` stays at least the number of scenarios)."""
QUICK_TRAINING_MAX_CYCLES = 24
"""``--quick``: training episodes end after this many turns (so the logs hold episode rewards)."""


def recipes_dir() -> Path:
    """``policies/paper``: the shipped recipes of the paper's experiments."""
    return policies_dir() / "paper"


def run_recipe_text(name: str, mode: str, quick: bool, source: Path | None = None) -> str:
    """The text of recipe ``name`` as an experiments run trains it (see the module docs).

    Args:
        name: Recipe stem (``policies/paper/NAME.toml``).
        mode: ``"grid"`` or ``"physics"``.
        quick: Shrink to a smoke test.
        source: Folder of the recipes (default :func:`recipes_dir`).

    Raises:
        FileNotFoundError: No such recipe.
    """
    path = (source or recipes_dir()) / f"{name}.toml"
    if not path.is_file():
        raise FileNotFoundError(f"recipe file not found: {path}")
    text = path.read_text(encoding="utf-8")
    if mode == "grid" and not quick:
        return text
    values = tomllib.loads(text)
    if mode == "physics":
        values["mode"] = "physics"
        values["observation"] = "paper_ego"
    if quick:
        n_scenarios = len(values.get("scenarios", []))
        values = _merged(values, QUICK_CHANGES)
        values["n_envs"] = max(values["n_envs"], n_scenarios)
        values["scenario"]["max_cycles"] = QUICK_TRAINING_MAX_CYCLES
    header = f"# Written by `evac2d experiments paper` from {path.name} ({mode}{', quick' if quick else ''}).\n"
    return header + to_toml(values)


def recipe_hash(text: str) -> str:
    """sha256 of a recipe's text."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def to_toml(values: Mapping[str, Any]) -> str:
    """TOML text of plain values (scalars, lists of scalars, tables, lists of tables)."""
    lines: list[str] = []
    _write_table(values, [], lines)
    return "\n".join(lines).strip() + "\n"


def _write_table(values: Mapping[str, Any], prefix: list[str], lines: list[str]) -> None:
    scalars = {k: v for k, v in values.items() if not isinstance(v, Mapping) and not _is_table_list(v)}
    for key, value in scalars.items():
        lines.append(f"{_key(key)} = {_value(value)}")
    for key, value in values.items():
        if isinstance(value, Mapping):
            lines += ["", f"[{'.'.join(_key(k) for k in [*prefix, key])}]"]
            _write_table(value, [*prefix, key], lines)
    for key, value in values.items():
        if _is_table_list(value):
            for entry in value:
                lines += ["", f"[[{'.'.join(_key(k) for k in [*prefix, key])}]]"]
                _write_table(entry, [*prefix, key], lines)


def _is_table_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write {value!r} to a recipe")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to a recipe")


def _merged(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping) and key != "policy_kwargs":
            merged[key] = _merged(merged[key], value)
        else:
            merged[key] = value
    return merged
