"""Running a training recipe: the model, logs, checkpoints, resume and the policy card.

``run_training("policies/paper_baseline_dqn.toml")`` writes, next to the recipe:

* ``paper_baseline_dqn.zip``: the final policy (SB3 zip; no replay buffer inside);
* ``paper_baseline_dqn.json``: the card (recipe, library versions, git commit
  and whether the tree was clean, wall time, steps, steps per second, final
  evaluation on held-out seeds; see :mod:`evac2d.training.card`);
* ``paper_baseline_dqn.run/``: ``progress.csv`` (SB3's CSV log),
  ``tensorboard/`` (if tensorboard is installed) and ``checkpoints/`` with
  ``paper_baseline_dqn_<steps>_steps.zip`` every ``checkpoint_interval``
  steps (each a complete policy that ``DQN.load`` loads) and, for DQN, the
  latest replay buffer ``paper_baseline_dqn_replay_buffer_<steps>_steps.pkl``;
  ``run.json`` records the algorithm, policy and mode, which a resumed run
  must keep; with ``anchor_kl_coef``, ``anchor.zip`` is the policy RL
  started from, which the KL penalty holds it near
  (:mod:`evac2d.training.anchored`).

A fresh run refuses to replace an earlier run's folder unless told to
(``overwrite=True``, ``evac2d train --overwrite``), which moves it aside to
``NAME.run.old-<time>/``; a fresh run that fails before its first checkpoint
removes its run folder (see :mod:`evac2d.training.runs`).

Everything the recipe says is checked before the run folder is touched (the
recipe's values at load time, then what needs the env and SB3's own checks
while building the model): a bad recipe ends with one
:class:`~evac2d.config.ConfigError` line and leaves no output behind.

Ctrl-C (``KeyboardInterrupt``) or SIGTERM saves a checkpoint and returns
(``TrainingResult.interrupted``); a killed run loses at most one checkpoint
interval. ``resume=True`` continues from the latest checkpoint: the step
counter, hence the learning-rate and exploration schedules (which SB3
computes from ``num_timesteps / total``), and the replay buffer are as they
were. The env copies restart fresh episodes, seeded with ``seed +
num_timesteps`` (and the global generators likewise), so a resumed run is
reproducible but not bitwise equal to an uninterrupted one. Stopped during
its ``[pretrain]`` cloning (before any checkpoint), a run keeps the rounds it
finished in its folder, and ``resume=True`` goes on with the cloning from the
last of them (:mod:`evac2d.training.imitation`: the same clone, bit for bit,
as without the stop), then RL.

No ``VecNormalize`` is used (the paper's observation is a small-integer
grid), so a checkpoint is just the zip.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from evac2d.atomic import atomic_output
from evac2d.config import ConfigError
from evac2d.training.buffers import LiveSlotReplayBuffer, LiveSlotRolloutBuffer
from evac2d.training.callbacks import (
    DeadSlotCallback,
    PeriodicCheckpointCallback,
    TqdmProgressCallback,
    latest_checkpoint,
    save_checkpoint,
)
from evac2d.training.card import (
    final_evaluation,
    init_policy_record,
    json_safe,
    library_versions,
    recipe_source_state,
)
from evac2d.training.hyperparameters import check_against_env
from evac2d.training.recipe import TrainingRecipe, algorithm_class, load_recipe
from evac2d.training.runs import (
    MANIFEST_KEYS,
    RunExistsError,
    RunPaths,
    check_fresh_run,
    check_resumable,
    remove_failed_run,
    start_fresh_run,
    terminate_as_interrupt,
    write_manifest,
)
from evac2d.training.vec_env import ParallelVecEnv, make_vec_env

__all__ = ["RunExistsError", "RunPaths", "TrainingResult", "build_env", "build_model", "final_evaluation",
           "library_versions", "load_checkpoint", "run_training", "train_recipe"]


@dataclass(frozen=True)
class TrainingResult:
    """What :func:`run_training` produced.

    Attributes:
        model: The trained (or interrupted) model.
        paths: The output paths.
        steps: ``num_timesteps`` at the end.
        interrupted: True if Ctrl-C or SIGTERM stopped the run (a checkpoint was saved, or during the
            cloning its finished rounds were kept; no card).
        card: The card's content (None when interrupted).
        checkpoint: The last checkpoint written (None when the cloning was interrupted).
    """

    model: BaseAlgorithm
    paths: RunPaths
    steps: int
    interrupted: bool
    card: dict[str, Any] | None
    checkpoint: Path | None


class _DumpLogsCallback(BaseCallback):
    """Dumps an off-policy model's logs every ``interval`` steps.

    SB3's off-policy ``log_interval`` counts episodes, and every dead-slot step
    ends an "episode", so logging by episodes would dump on nearly every step.
    """

    def __init__(self, interval: int) -> None:
        super().__init__()
        self.interval = interval
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = self.model.num_timesteps + self.interval

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self._next and isinstance(self.model, OffPolicyAlgorithm):
            self._next = self.model.num_timesteps + self.interval
            self.model.dump_logs()
        return True


class _WallClockCallback(BaseCallback):
    """Stops learning at a wall-clock deadline (``time.perf_counter`` seconds); see ``max_wall_time_s``."""

    def __init__(self, deadline: float) -> None:
        super().__init__()
        self.deadline = deadline
        self.stopped = False

    def _on_step(self) -> bool:
        if time.perf_counter() >= self.deadline:
            self.stopped = True
            return False
        return True


def run_training(recipe_path: str | Path, resume: bool = False, *, overwrite: bool = False,
                 callbacks: Sequence[BaseCallback] = (), progress_bar: bool = True, verbose: int = 0,
                 address: str | None = None) -> TrainingResult | Any:
    """Train the policy a recipe file describes (see the module docs for the outputs).

    A recipe with ``backend = "rllib"`` goes to
    :func:`evac2d.training.rllib_backend.train_rllib` (returning its
    ``RLlibTrainingResult``); ``callbacks`` and ``verbose`` are SB3's only.

    Args:
        recipe_path: The recipe TOML file; outputs go next to it, named after it.
        resume: Continue from the latest checkpoint in the run folder (before the first one: the cloning
            from its last finished round).
        overwrite: Start afresh even if the run folder holds an earlier run,
            which is moved aside to ``NAME.run.old-<time>`` (see :mod:`evac2d.training.runs`).
        callbacks: Extra SB3 callbacks (e.g. for tests).
        progress_bar: Show a tqdm bar with steps/s and time remaining.
        verbose: SB3 verbosity.
        address: RLlib recipes: the Ray cluster to join (None: ``RAY_ADDRESS``, else a local Ray).

    Raises:
        FileNotFoundError: No recipe file, or ``resume`` without a checkpoint or a finished cloning round.
        RunExistsError: Neither ``resume`` nor ``overwrite``, and the run folder holds an earlier run.
        ConfigError: An invalid recipe (the message names the file and key).
        ValueError: Both ``resume`` and ``overwrite``.
    """
    recipe_path = Path(recipe_path)
    recipe = load_recipe(recipe_path)
    if recipe.backend == "rllib":
        from evac2d.training.rllib_backend import train_rllib

        return train_rllib(recipe, RunPaths.for_recipe(recipe_path), resume=resume, overwrite=overwrite,
                           address=address, progress=progress_bar)
    return train_recipe(recipe, RunPaths.for_recipe(recipe_path), resume=resume, overwrite=overwrite,
                        callbacks=callbacks, progress_bar=progress_bar, verbose=verbose)


def _where(recipe: TrainingRecipe) -> str:
    return f"{recipe.source}: " if recipe.source else ""


def build_env(recipe: TrainingRecipe) -> ParallelVecEnv:
    """The recipe's VecEnv, after the checks that need its observation space.

    Raises:
        ConfigError: The scenario cannot be built in the recipe's mode, or a
            hyperparameter does not fit the env (one line naming the file and key).
    """
    scenarios = recipe.scenarios or recipe.scenario  # a single scenario keeps its "[scenario]" label
    try:
        env = make_vec_env(scenarios, recipe.mode, recipe.n_envs, recipe.seed)
    except ValueError as error:  # MapError, the envs' own checks, differing spaces: one-line messages
        raise ConfigError(f"{_where(recipe)}{error}") from None
    try:
        check_against_env(recipe.algorithm, recipe.policy, recipe.hyperparameters, env.observation_space,
                          env.num_envs, _where(recipe))
    except ConfigError:
        env.close()
        raise
    return env


def build_model(recipe: TrainingRecipe, env: ParallelVecEnv, tensorboard: bool = False,
                verbose: int = 0) -> BaseAlgorithm:
    """A fresh SB3 model of the recipe on ``env`` (with the live-slot buffers).

    Raises:
        ConfigError: SB3 or torch refused an argument (one line naming the file).
    """
    cls = model_class(recipe)
    kwargs = recipe.sb3_kwargs()
    if recipe.anchor_kl_coef:
        kwargs["anchor_kl_coef"] = recipe.anchor_kl_coef
    if recipe.algorithm == "DQN":
        kwargs["replay_buffer_class"] = LiveSlotReplayBuffer
    else:
        kwargs["rollout_buffer_class"] = LiveSlotRolloutBuffer
    kwargs.setdefault("device", "cpu")
    try:
        return cls(recipe.policy, env, seed=recipe.seed, verbose=verbose, **kwargs)
    except (AssertionError, ValueError, TypeError) as error:  # SB3 checks with asserts; torch with both
        first_line = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ConfigError(f"{_where(recipe)}Stable-Baselines3 refused the recipe's {recipe.algorithm} "
                          f"arguments: {first_line}") from None


def model_class(recipe: TrainingRecipe) -> type[BaseAlgorithm]:
    """The class that trains ``recipe``: its SB3 algorithm, or :class:`~evac2d.training.anchored.AnchoredPPO`."""
    if recipe.anchor_kl_coef:
        from evac2d.training.anchored import AnchoredPPO

        return AnchoredPPO
    return algorithm_class(recipe.algorithm)


def _set_anchor(model: BaseAlgorithm, paths: RunPaths, resume: bool) -> None:
    """Freeze the policy RL starts from as ``model``'s anchor, kept in ``NAME.run/anchor.zip`` for a resume."""
    from evac2d.training.anchored import AnchoredPPO

    if not isinstance(model, AnchoredPPO):
        return
    anchor_file = paths.run / "anchor.zip"
    if resume:
        if not anchor_file.is_file():
            raise FileNotFoundError(f"cannot resume: {anchor_file} (the policy anchor_kl_coef holds the run near) "
                                    "is missing")
        from stable_baselines3.common.save_util import load_from_zip_file

        _, params, _ = load_from_zip_file(str(anchor_file), device="cpu", print_system_info=False)
        model.set_anchor(params["policy"])
        return
    model.set_anchor()
    with atomic_output(anchor_file) as tmp:
        model.save(str(tmp))


def train_recipe(recipe: TrainingRecipe, paths: RunPaths, resume: bool = False,
                 callbacks: Sequence[BaseCallback] = (), progress_bar: bool = True,
                 verbose: int = 0, overwrite: bool = False) -> TrainingResult:
    """Train ``recipe`` writing to ``paths``; see :func:`run_training`."""
    import torch

    if resume and overwrite:
        raise ValueError("resume and overwrite exclude each other: --resume continues the earlier run, "
                         "--overwrite moves it aside and starts again")
    source_tree = recipe_source_state(recipe, own_outputs=(paths.policy, paths.card, paths.run))
    earlier = False if resume else check_fresh_run(paths, overwrite)
    # stopped before RL began: the cloning goes on, on a fresh model
    from_checkpoint = resume and not _cloning_to_continue(recipe, paths)
    if recipe.torch_threads:
        torch.set_num_threads(recipe.torch_threads)
    env = build_env(recipe)
    try:
        model, resumed_from = _load_or_build(recipe, paths, env, from_checkpoint, verbose)
    except BaseException:
        env.close()
        raise
    if not resume:
        moved = start_fresh_run(paths, earlier)
        if moved is not None:
            print(f"moved the earlier run {paths.run} to {moved}")
    try:
        return _train(recipe, paths, env, model, resumed_from, from_checkpoint, callbacks, progress_bar,
                      source_tree)
    except BaseException:
        from evac2d.training.imitation import finished_rounds

        if not resume:
            if finished_rounds(paths.run):  # a failure after some cloning rounds: they are kept
                print(f"the finished cloning rounds are kept in {paths.run}; "
                      f"continue with {_resume_command(recipe)}", file=sys.stderr)
            else:
                remove_failed_run(paths)
        env.close()
        raise


def _resume_command(recipe: TrainingRecipe) -> str:
    """The command that resumes ``recipe``'s run."""
    return f"evac2d train {recipe.source or 'RECIPE'} --resume"


def _cloning_to_continue(recipe: TrainingRecipe, paths: RunPaths) -> bool:
    """Whether a resumed run goes on with its cloning: ``[pretrain]``, no checkpoint yet, a finished round kept.

    Raises:
        ConfigError: The recipe's algorithm, policy or mode differ from the run's (:func:`check_resumable`).
    """
    from evac2d.training.imitation import finished_rounds

    if recipe.pretrain is None or (paths.checkpoints.is_dir() and latest_checkpoint(paths.checkpoints)):
        return False
    if finished_rounds(paths.run) == 0:
        return False
    check_resumable({key: getattr(recipe, key) for key in MANIFEST_KEYS}, paths, None, _where(recipe))
    return True


def _load_or_build(recipe: TrainingRecipe, paths: RunPaths, env: ParallelVecEnv, resume: bool,
                   verbose: int) -> tuple[BaseAlgorithm, int]:
    """The model to train and the steps it has already (touches no file of the run)."""
    if not resume:
        model = build_model(recipe, env, verbose=verbose)
        if recipe.init_policy is not None:
            load_initial_weights(model, Path(recipe.init_policy), _where(recipe))
        return model, 0
    latest = latest_checkpoint(paths.checkpoints) if paths.checkpoints.is_dir() else None
    if latest is None:
        raise FileNotFoundError(f"cannot resume: no checkpoint in {paths.checkpoints}")
    checkpoint, resumed_from, replay_buffer = latest
    check_resumable({key: getattr(recipe, key) for key in MANIFEST_KEYS}, paths, checkpoint, _where(recipe))
    model = load_checkpoint(recipe, env, checkpoint, verbose=verbose)
    if model.num_timesteps != resumed_from:
        raise ValueError(f"{checkpoint}: holds {model.num_timesteps} steps, its name says {resumed_from}")
    if isinstance(model, OffPolicyAlgorithm):
        if replay_buffer is None:
            raise FileNotFoundError(f"cannot resume {checkpoint}: its replay buffer "
                                    f"({paths.checkpoints}/*_replay_buffer_{resumed_from}_steps.pkl) is missing")
        model.load_replay_buffer(str(replay_buffer))
    model.set_random_seed(recipe.seed + resumed_from)
    return model, resumed_from


def load_initial_weights(model: BaseAlgorithm, path: Path, where: str = "") -> None:
    """Set ``model``'s weights to those of the saved SB3 model at ``path`` (the recipe's ``init_policy``).

    Raises:
        ConfigError: The saved model's observation or action space, or its network, differs from
            ``model``'s (one line naming ``init_policy``, the file and what differs).
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, params, _ = load_from_zip_file(str(path), device="cpu", print_system_info=False)
    except Exception as error:  # a zip of another library version or no SB3 model at all
        raise ConfigError(f"{where}invalid value for 'init_policy': {str(path)!r} cannot be read as a "
                          f"Stable-Baselines3 model ({type(error).__name__}: {error}); valid: a model saved by "
                          "evac2d train") from None
    for name in ("observation_space", "action_space"):
        theirs, ours = (data or {}).get(name), getattr(model, name)
        if theirs is not None and (type(theirs) is not type(ours) or getattr(theirs, "shape", None) != ours.shape
                                   or getattr(theirs, "n", None) != getattr(ours, "n", None)):
            raise ConfigError(f"{where}invalid value for 'init_policy': {str(path)!r} acts on {name} {theirs}, "
                              f"the recipe's is {ours}; valid: a model trained on the recipe's observation")
    try:
        model.set_parameters(params, exact_match=True, device="cpu")
    except (RuntimeError, ValueError, KeyError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ConfigError(f"{where}invalid value for 'init_policy': {str(path)!r} holds another network than the "
                          f"recipe's ({first}); valid: a model with the recipe's algorithm and policy_kwargs") from None


def _train(recipe: TrainingRecipe, paths: RunPaths, env: ParallelVecEnv, model: BaseAlgorithm, resumed_from: int,
           resume: bool, callbacks: Sequence[BaseCallback], progress_bar: bool,
           source_tree: dict[str, Any]) -> TrainingResult:
    """Learn, checkpoint, save the policy and write the card (the run folder is ready)."""
    if resume and paths.progress_csv.exists():
        paths.progress_csv.rename(paths.run / f"progress.before_{resumed_from}.csv")
    paths.checkpoints.mkdir(parents=True, exist_ok=True)
    if not paths.manifest.exists():
        write_manifest(paths, {**{key: getattr(recipe, key) for key in MANIFEST_KEYS},
                               "observation_space": str(env.observation_space), "slots": env.num_envs,
                               "recipe": str(recipe.source) if recipe.source else None})
    run_start = time.perf_counter()
    init_record = init_policy_record(recipe)  # before learning: the run may write over that file
    try:
        with terminate_as_interrupt():
            pretrain_stats = _pretrain(recipe, paths, model, resume)
    except KeyboardInterrupt:
        from evac2d.training.imitation import finished_rounds

        kept = finished_rounds(paths.run)
        if kept == 0:
            raise  # nothing to go on from: a fresh run's folder is removed as after any early stop
        print(f"interrupted during the cloning; its {kept} finished round(s) are kept in {paths.run}; "
              f"continue with {_resume_command(recipe)}")
        return TrainingResult(model, paths, int(model.num_timesteps), True, None, None)
    _set_anchor(model, paths, resume)
    model.set_logger(_make_logger(paths))

    checkpointer = PeriodicCheckpointCallback(paths.checkpoints, recipe.name, recipe.checkpoint_interval)
    all_callbacks: list[BaseCallback] = [DeadSlotCallback(), checkpointer]
    if isinstance(model, OffPolicyAlgorithm):
        all_callbacks.append(_DumpLogsCallback(max(recipe.total_steps // 200, env.num_envs)))
    if progress_bar:
        all_callbacks.append(TqdmProgressCallback())
    wall_clock = _WallClockCallback(run_start + recipe.max_wall_time_s) if recipe.max_wall_time_s else None
    if wall_clock is not None:
        all_callbacks.append(wall_clock)
    all_callbacks.extend(callbacks)
    remaining = recipe.total_steps - model.num_timesteps
    start = time.perf_counter()
    interrupted = False
    if remaining > 0:
        try:
            with terminate_as_interrupt():
                model.learn(total_timesteps=remaining, callback=CallbackList(all_callbacks),
                            reset_num_timesteps=not resume,
                            log_interval=None if isinstance(model, OffPolicyAlgorithm) else 1, progress_bar=False)
        except KeyboardInterrupt:
            interrupted = True
    wall = time.perf_counter() - start
    trained = int(model.num_timesteps) - resumed_from
    checkpoint = save_checkpoint(model, paths.checkpoints, recipe.name)
    model.logger.close()
    if interrupted:
        print(f"interrupted at {model.num_timesteps} steps; checkpoint saved to {checkpoint}; "
              f"continue with resume=True ({_resume_command(recipe)})")
        return TrainingResult(model, paths, int(model.num_timesteps), True, None, checkpoint)
    with atomic_output(paths.policy) as tmp:
        model.save(str(tmp))
    evaluation = None
    if recipe.eval_episodes:
        try:
            evaluation = final_evaluation(model, recipe)
        except Exception as error:  # the policy is saved; a failing evaluation must not lose the run
            warnings.warn(f"final evaluation of {recipe.name} failed: {error!r}; the card records the error")
            evaluation = {"error": repr(error)}
    card = {
        "name": recipe.name,
        "recipe": recipe.to_dict(),
        "versions": library_versions(),
        **source_tree,  # git_commit, tree_clean, uncommitted
        "steps": int(model.num_timesteps),
        "resumed_from_steps": resumed_from,
        "replay_buffer_size": recipe.replay_buffer_size,
        "wall_time_s": round(wall, 2),
        "stopped_by_wall_time": bool(wall_clock is not None and wall_clock.stopped),
        "steps_per_second": round(trained / wall, 1) if wall > 0 else None,
        "evaluation": evaluation,
        **({"init_policy": init_record} if init_record is not None else {}),
        **({"pretrain": pretrain_stats,
            "total_wall_time_s": round(wall + float(pretrain_stats.get("wall_time_s", 0.0)), 2)}
           if pretrain_stats is not None else {}),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    with atomic_output(paths.card) as tmp:
        tmp.write_text(json.dumps(json_safe(card), indent=2, default=str, allow_nan=False) + "\n", encoding="utf-8")
    return TrainingResult(model, paths, int(model.num_timesteps), False, card, checkpoint)


def _pretrain(recipe: TrainingRecipe, paths: RunPaths, model: BaseAlgorithm, resume: bool) -> dict[str, Any] | None:
    """Behaviour cloning of a run with ``[pretrain]`` before its RL, kept round by round in the run folder.

    A run stopped during the cloning goes on from its last finished round (see
    :mod:`evac2d.training.imitation`); one resumed from a checkpoint reads the statistics back.

    Writes ``NAME.run/pretrained.zip`` (the cloned policy, before any RL) and
    ``NAME.run/pretrain.json`` (the statistics, which a resumed run reads back for the card).
    """
    stats_file = paths.run / "pretrain.json"
    if recipe.pretrain is None:
        return None
    if resume:
        return json.loads(stats_file.read_text(encoding="utf-8")) if stats_file.is_file() else None
    from evac2d.training.imitation import pretrain

    stats = pretrain(model, recipe.pretrain, recipe.training_scenarios, recipe.mode, progress=paths.run)
    with atomic_output(paths.run / "pretrained.zip") as tmp:
        model.save(str(tmp))
    stats["policy"] = str(paths.run / "pretrained.zip")
    with atomic_output(stats_file) as tmp:
        tmp.write_text(json.dumps(json_safe(stats), indent=2, default=str, allow_nan=False) + "\n",
                       encoding="utf-8")
    return stats


def load_checkpoint(recipe: TrainingRecipe, env: ParallelVecEnv, checkpoint: Path, verbose: int = 0) -> BaseAlgorithm:
    """Load ``checkpoint`` onto ``env``.

    Raises:
        ConfigError: SB3 cannot load it onto this env (e.g. the observation space changed), one line.
    """
    cls = model_class(recipe)
    try:
        return cls.load(str(checkpoint), env=env, device="cpu", verbose=verbose)
    except (AssertionError, ValueError, KeyError, TypeError) as error:
        first_line = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ConfigError(f"{_where(recipe)}cannot resume from {checkpoint}: {first_line}; restore the recipe it "
                          "was trained with, or start again with --overwrite") from None


def _make_logger(paths: RunPaths) -> Logger:
    formats: list[KVWriter] = [CSVOutputFormat(str(paths.progress_csv))]
    try:
        from stable_baselines3.common.logger import TensorBoardOutputFormat

        formats.append(TensorBoardOutputFormat(str(paths.tensorboard)))
    except (ImportError, AssertionError):  # tensorboard not installed: CSV only
        pass
    return Logger(folder=str(paths.run), output_formats=formats)
