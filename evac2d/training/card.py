"""What a policy card records besides the recipe: the final evaluation, versions, the source tree.

* :func:`final_evaluation`: the deterministic policy over the recipe's held-out
  seeds (``eval_seed ...``, see :mod:`evac2d.training.recipe`), recorded with
  the tuning seeds they were kept apart from.
* :func:`git_state`: the commit and whether the tree had uncommitted changes
  (``git status --porcelain``), taken when the run starts, before the run
  writes anything. The run's own outputs (``NAME.zip``, ``NAME.json``,
  ``NAME.run*``) do not count: an earlier run's results are not code.
* :func:`source_state` (:func:`recipe_source_state` for a run): that of
  the recipe's tree and, when the evac2d package that runs lives in another
  repository (a worktree run without ``PYTHONPATH`` imports the editable
  install's tree), that one's too.
* :func:`library_versions`.
* :func:`init_policy_record`: the saved model a run started from (``init_policy``),
  by its :func:`file_hash`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import platform
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from evac2d.training.recipe import TrainingRecipe

EVALUATION_NOTE = ("held-out seeds: disjoint from tuning_seeds (used to tune the recipe and for any periodic "
                   "evaluation) and from every training env reset; tune on tuning_seeds, never on these")
UNCOMMITTED_SHOWN = 50
"""At most this many ``git status --porcelain`` lines go into the card."""
CODE_FOLDER = Path(__file__).resolve().parents[1]
"""The folder of the evac2d package that runs."""


def final_evaluation(model: BaseAlgorithm | Any, recipe: TrainingRecipe, episodes: int | None = None,
                     seed: int | None = None) -> dict[str, Any]:
    """The card's evaluation: deterministic policy, ``eval_max_cycles``, via :func:`evac2d.eval.evaluate.evaluate`.

    Args:
        model: The trained SB3 model, or a policy (anything with ``act``, e.g. an
            :class:`~evac2d.eval.policies.RLlibPolicy`).
        recipe: Its recipe (scenario, mode, ``eval_episodes``, ``eval_seed``, ``tuning_seeds``).
        episodes: Episodes instead of ``recipe.eval_episodes``.
        seed: First seed instead of ``recipe.eval_seed``.

    Returns:
        ``{"episodes", "seeds": [first, last), "tuning_seeds": [first, last), "note", "mode",
        "max_cycles", "metrics": aggregate}``; for a mix of scenarios ``"by_scenario"``, one
        ``{"scenario": "scenarios[k]", "map", "n_robots", "metrics"}`` per scenario (each over
        the same seeds), instead of ``"metrics"``.
    """
    from evac2d.eval.evaluate import evaluate
    from evac2d.eval.metrics import aggregate
    from evac2d.eval.policies import SB3Policy

    episodes = recipe.eval_episodes if episodes is None else episodes
    seed = recipe.eval_seeds[0] if seed is None else seed
    policy = model if hasattr(model, "act") else SB3Policy(model, name=recipe.name)

    def metrics(scenario: Any) -> dict[str, Any]:
        scenario = dataclasses.replace(scenario, max_cycles=recipe.eval_max_cycles)
        return aggregate(evaluate(policy, scenario=scenario, mode=recipe.mode, episodes=episodes, seed=seed))

    card: dict[str, Any] = {"episodes": episodes, "seeds": [seed, seed + episodes],
                            "tuning_seeds": list(recipe.tuning_seeds), "note": EVALUATION_NOTE, "mode": recipe.mode,
                            "max_cycles": recipe.eval_max_cycles}
    if not recipe.scenarios:
        card["metrics"] = metrics(recipe.scenario)
    else:
        card["by_scenario"] = [{"scenario": f"scenarios[{k}]", "map": scenario.map, "n_robots": scenario.n_robots,
                                "metrics": metrics(scenario)} for k, scenario in enumerate(recipe.scenarios)]
    return card


def library_versions() -> dict[str, str | None]:
    """Versions of evac2d, SB3, torch, PettingZoo, Gymnasium, pymunk, numpy, Ray (None if absent) and Python."""
    from importlib import metadata

    versions: dict[str, str | None] = {}
    for name in ("evac2d", "stable-baselines3", "torch", "pettingzoo", "gymnasium", "pymunk", "numpy", "ray"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    versions["python"] = platform.python_version()
    return versions


def _git(folder: Path, *args: str) -> str | None:
    """``git ARGS`` in ``folder``: its stdout, or None (no git, not a repository, an error)."""
    if shutil.which("git") is None:
        return None
    try:
        out = subprocess.run(["git", *args], cwd=folder, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_commit(folder: Path) -> str | None:
    """``git rev-parse HEAD`` in ``folder``, or None outside a repository / without git."""
    out = _git(folder, "rev-parse", "HEAD")
    if out is None or not out.strip():
        return None
    return out.strip()


def git_state(folder: Path, own_outputs: Sequence[Path] = ()) -> dict[str, Any]:
    """The commit of ``folder``'s repository and whether its tree is clean.

    Args:
        folder: A folder inside the repository (the recipe's).
        own_outputs: Files and folders of the run itself; changes under them
            (and under ``<folder>.old-*`` beside a folder) are not counted.

    Returns:
        ``{"git_commit": sha or None, "tree_clean": bool or None, "uncommitted": [porcelain lines]}``;
        None values outside a repository or without git.
    """
    commit = git_commit(folder)
    status = _git(folder, "status", "--porcelain")
    root = _repository_root(folder)
    if commit is None or status is None or root is None:
        return {"git_commit": commit, "tree_clean": None, "uncommitted": []}
    skipped: list[str] = []
    for output in own_outputs:
        try:
            relative = Path(output).resolve().relative_to(root).as_posix()
        except ValueError:
            continue
        skipped.append(relative)
        skipped.append(relative + ".old-")
    lines = [line for line in status.splitlines() if line.strip()]
    changed = [line for line in lines if not _is_own(line[3:], skipped)]
    return {"git_commit": commit, "tree_clean": not changed, "uncommitted": changed[:UNCOMMITTED_SHOWN]}


def source_state(recipe_folder: Path, own_outputs: Sequence[Path] = (),
                 code_folder: Path | None = None) -> dict[str, Any]:
    """:func:`git_state` of the recipe's repository, and of the running code's when that is another one.

    Args:
        recipe_folder: A folder inside the recipe's repository.
        own_outputs: The run's own files (see :func:`git_state`).
        code_folder: The evac2d package that runs (default :data:`CODE_FOLDER`).

    Returns:
        :func:`git_state` of ``recipe_folder``; when the code is in another
        repository, also ``"code": {"path", "git_commit", "tree_clean",
        "uncommitted"}`` of that repository, and ``tree_clean`` is False if
        either tree has changes. Code that no repository tracks (an installed
        wheel, even in a virtual environment inside one) adds nothing: the
        card's versions name it.
    """
    state = git_state(recipe_folder, own_outputs)
    code_folder = CODE_FOLDER if code_folder is None else code_folder
    code_root = _repository_root(code_folder)
    tracked = (_git(code_folder, "ls-files", "--", ".") or "").strip()
    if code_root is None or not tracked or code_root == _repository_root(recipe_folder):
        return state  # no repository tracks the code (an install), or it is the recipe's
    code = git_state(code_folder, own_outputs)
    state["code"] = {"path": str(code_root), **code}
    if code["tree_clean"] is False:
        state["tree_clean"] = False
    return state


def code_note(state: dict[str, Any]) -> str | None:
    """The line a run prints when :func:`source_state` found the code in another repository, else None."""
    code = state.get("code")
    if code is None:
        return None
    commit = (code["git_commit"] or "unknown")[:7]
    changes = "with uncommitted changes" if code["tree_clean"] is False else "clean"
    return (f"note: the evac2d code that runs is in {code['path']} (commit {commit}, {changes}), not in the "
            f"recipe's repository; the card records both trees")


def recipe_source_state(recipe: TrainingRecipe, own_outputs: Sequence[Path] = ()) -> dict[str, Any]:
    """:func:`source_state` of a run of ``recipe`` (its file's folder, else the working folder), taken before
    the run writes anything; prints :func:`code_note`'s line when the code is another repository's."""
    state = source_state(recipe.source.parent if recipe.source else Path.cwd(), own_outputs)
    note = code_note(state)
    if note:
        print(note)
    return state


def file_hash(path: Path) -> str:
    """sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def init_policy_record(recipe: TrainingRecipe) -> dict[str, Any] | None:
    """What the card records of the recipe's ``init_policy``: path, SHA-256, and its own card's commit if beside it."""
    if recipe.init_policy is None:
        return None
    path = Path(recipe.init_policy)
    record: dict[str, Any] = {"path": str(path), "sha256": file_hash(path)}
    card = path.with_suffix(".json")
    if card.is_file():
        try:
            record["card_git_commit"] = json.loads(card.read_text(encoding="utf-8")).get("git_commit")
        except (OSError, ValueError):
            record["card_git_commit"] = None
    return record


def _repository_root(folder: Path) -> Path | None:
    """The top folder of ``folder``'s repository, or None outside one / without git."""
    top = _git(folder, "rev-parse", "--show-toplevel")
    return Path(top.strip()).resolve() if top and top.strip() else None


def _is_own(path: str, skipped: list[str]) -> bool:
    path = path.split(" -> ")[-1].strip('"').rstrip("/")
    return any(path == s or path.startswith(s.rstrip("/") + "/") or (s.endswith(".old-") and path.startswith(s))
               for s in skipped)


def json_safe(value: object) -> object:
    """``value`` with every NaN or infinite float replaced by ``None``, so that it is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
