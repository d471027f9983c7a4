"""A recipe's run folder: where outputs go, what an earlier run left, what a resumed run must keep.

``policies/NAME.toml`` trains into ``policies/NAME.zip`` (the policy),
``policies/NAME.json`` (the card) and ``policies/NAME.run/`` (checkpoints,
logs, ``run.json``).

* **An earlier run is never lost silently.** A fresh run (no ``resume``)
  refuses to start when ``NAME.run/`` holds any file, naming the folder and
  the two ways on: ``--resume`` continues it, ``--overwrite`` *moves it aside*
  to ``NAME.run.old-<YYYYmmdd-HHMMSS>/`` (nothing is deleted; the earlier
  ``NAME.zip`` / ``NAME.json``, which the new run replaces when it ends, are
  copied into it too). A run folder holding only empty folders is not a run
  and is removed.
* **A failed run leaves nothing half-made.** A fresh run that fails before its
  first checkpoint removes the run folder it created (no empty
  ``NAME.run/checkpoints/``).
* **A resumed run is the same run.** ``run.json`` records the algorithm,
  policy and mode; resuming after any of them changed in the recipe is
  refused with one line (so is loading a checkpoint SB3 cannot put on the
  recipe's env).
* **A stopped run checkpoints.** :func:`terminate_as_interrupt` makes SIGTERM
  a Ctrl-C while a run trains (both backends).
"""

from __future__ import annotations

import json
import shutil
import signal
import threading
import time
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evac2d.atomic import atomic_output
from evac2d.config import ConfigError

MANIFEST_KEYS = ("algorithm", "policy", "mode")
"""Recipe keys a resumed run must keep (``NAME.run/run.json`` records them)."""


class RunExistsError(FileExistsError, ValueError):
    """A fresh run would replace an earlier run's folder (use resume or overwrite)."""


@dataclass(frozen=True)
class RunPaths:
    """Where a recipe's outputs go (next to the recipe, named after it)."""

    policy: Path
    card: Path
    run: Path
    checkpoints: Path
    tensorboard: Path
    progress_csv: Path
    manifest: Path

    @classmethod
    def for_recipe(cls, recipe_path: Path) -> RunPaths:
        """The outputs of the recipe file ``recipe_path`` (``NAME.toml``)."""
        base = recipe_path.with_suffix("")
        run = base.with_name(base.name + ".run")
        return cls(policy=base.with_name(base.name + ".zip"), card=base.with_name(base.name + ".json"), run=run,
                   checkpoints=run / "checkpoints", tensorboard=run / "tensorboard",
                   progress_csv=run / "progress.csv", manifest=run / "run.json")


def holds_files(folder: Path) -> bool:
    """True if ``folder`` exists and holds at least one file (at any depth)."""
    return folder.is_dir() and any(p.is_file() for p in folder.rglob("*"))


def check_fresh_run(paths: RunPaths, overwrite: bool) -> bool:
    """Whether a fresh run must move an earlier run aside; refuse if that needs ``overwrite``.

    Returns:
        True if ``paths.run`` holds an earlier run (and ``overwrite`` allows moving it aside).

    Raises:
        RunExistsError: An earlier run is there and ``overwrite`` is False (one line naming the
            folder and the two options).
    """
    if not holds_files(paths.run):
        return False
    if not overwrite:
        raise RunExistsError(f"{paths.run} holds an earlier run (checkpoints, logs); continue it with --resume, "
                             f"or start again with --overwrite (which moves it to {paths.run.name}.old-<time>)")
    return True


def move_aside(paths: RunPaths) -> Path:
    """Move the earlier run to ``NAME.run.old-<time>`` (with copies of ``NAME.zip`` / ``NAME.json`` / ``NAME.rllib/``).

    Returns:
        The folder the earlier run now lives in.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S")
    target = paths.run.with_name(f"{paths.run.name}.old-{stamp}")
    n = 1
    while target.exists():
        n += 1
        target = paths.run.with_name(f"{paths.run.name}.old-{stamp}-{n}")
    paths.run.rename(target)
    for output in (paths.policy, paths.card):
        if output.is_file():
            shutil.copy2(output, target / output.name)
    rllib_policy = paths.policy.with_suffix(".rllib")  # an RLlib run's policy folder (replaced by the new run)
    if rllib_policy.is_dir():
        shutil.copytree(rllib_policy, target / rllib_policy.name)
    return target


def start_fresh_run(paths: RunPaths, earlier: bool) -> Path | None:
    """Make room for a fresh run: move an earlier run aside, drop a folder of empty folders.

    Returns:
        Where the earlier run went, or None.
    """
    if earlier:
        return move_aside(paths)
    if paths.run.is_dir():
        shutil.rmtree(paths.run)  # holds no file (check_fresh_run)
    return None


def remove_failed_run(paths: RunPaths) -> None:
    """Remove the run folder of a fresh run that failed before its first checkpoint.

    A checkpoint is an SB3 ``NAME_<steps>_steps.zip`` or an RLlib ``NAME_<steps>_steps/`` folder.
    """
    if paths.run.is_dir() and not any(paths.checkpoints.glob("*_steps*")):
        shutil.rmtree(paths.run, ignore_errors=True)


def write_manifest(paths: RunPaths, values: dict[str, Any]) -> None:
    """Write ``run.json`` (the :data:`MANIFEST_KEYS` and whatever else ``values`` holds)."""
    with atomic_output(paths.manifest) as tmp:
        tmp.write_text(json.dumps(values, indent=1) + "\n", encoding="utf-8")


def checkpoint_algorithm(checkpoint: Path) -> str | None:
    """The SB3 algorithm that saved ``checkpoint``, or None if its ``data`` does not tell.

    DQN saves a ``stable_baselines3.dqn`` policy class; PPO and A2C both save
    ``ActorCriticPolicy``, and only PPO has ``clip_range``.
    """
    try:
        with zipfile.ZipFile(checkpoint) as archive:
            data = json.loads(archive.read("data"))
        module = str(data["policy_class"]["__module__"])
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        return None
    if ".dqn." in module:
        return "DQN"
    if "gae_lambda" in data:  # an on-policy algorithm
        return "PPO" if "clip_range" in data else "A2C"
    return None


def check_resumable(values: dict[str, Any], paths: RunPaths, checkpoint: Path | None, where: str = "") -> None:
    """Refuse to resume a run whose algorithm, policy or mode the recipe has changed since.

    Args:
        values: The recipe's current :data:`MANIFEST_KEYS` values.
        paths: The run's paths (``run.json`` is read if present).
        checkpoint: The checkpoint to resume from (its algorithm is read from it), None before the first.
        where: Prefix of the message (``"FILE: "``).

    Raises:
        ConfigError: One line naming the run folder, the key and both values.
    """
    recorded: dict[str, Any] = {}
    if paths.manifest.is_file():
        try:
            recorded = json.loads(paths.manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            recorded = {}
    saved_by = checkpoint_algorithm(checkpoint) if checkpoint is not None else None
    if saved_by is not None:
        recorded["algorithm"] = saved_by
    for key in MANIFEST_KEYS:
        if key in recorded and recorded[key] != values[key]:
            raise ConfigError(f"{where}cannot resume {paths.run}: it was trained with {key} = {recorded[key]!r}, "
                              f"the recipe now says {values[key]!r}; put {key} = {recorded[key]!r} back, or start "
                              "again with --overwrite")


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM (``kill``, a scheduler's stop) like Ctrl-C while training: checkpoint, then exit.

    Background jobs started from a script ignore SIGINT, so SIGTERM is how
    they are stopped; without this, the run would lose up to one checkpoint
    interval.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
