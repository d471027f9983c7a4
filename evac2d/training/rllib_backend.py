"""Training a recipe with ``backend = "rllib"``: RLlib's PPO on Ray, one policy for every robot.

``evac2d train recipe.toml`` runs this for an RLlib recipe (keys in
:mod:`evac2d.training.rllib_settings`). What it does:

* **Ray.** :func:`ray_session` joins the cluster at ``address`` (``evac2d
  train --address ADDR``, else the ``RAY_ADDRESS`` variable) or starts a small
  local Ray (CPUs of this machine, a 256 MB object store, no dashboard, logs
  in a temporary folder) and shuts down what it started. A session that is
  already up (a test fixture, a driver script) is used as it is.
* **Env and policy.** The Parallel env of the recipe's mode, through
  :class:`~evac2d.envs.rllib.EvacuationMultiAgentEnv`; every robot maps to
  the one module :data:`SHARED_POLICY` (:func:`policy_mapping`: parameter
  sharing, as the SB3 path does). ``torch_threads`` applies to the driver
  (where the learner runs). ``total_steps``, ``train_batch_size`` and
  ``checkpoint_interval`` count robot turns (RLlib's ``agent_steps``), as
  SB3's timesteps do. ``[rllib] env_runners`` remote EnvRunners (0: sample in
  the driver) each step ``num_envs_per_runner`` env copies. RLlib's seed is
  the recipe's ``seed`` (runner ``w`` first resets with ``seed + w``).
* **Outputs**, next to the recipe as for SB3 runs (:mod:`evac2d.training.runs`):
  ``NAME.rllib/`` the final policy (the shared RLModule's checkpoint, which
  :func:`evac2d.eval.policies.load_policy` loads), ``NAME.json`` the card
  (:mod:`evac2d.training.card`: recipe, versions, git state, steps/s, held-out
  evaluation), ``NAME.run/`` with ``run.json``, ``progress.csv`` (one row per
  training iteration; the columns ``plot curves`` reads, the reward being the
  mean return per robot) and ``checkpoints/NAME_<steps>_steps/`` (complete
  Algorithm checkpoints every ``checkpoint_interval`` robot turns and at the end).
* **Resume.** ``resume=True`` builds the Algorithm and restores the latest
  checkpoint (weights, optimizer, step counters); the recipe's ``backend``,
  ``algorithm`` and ``mode`` must be those recorded in ``run.json``. Ctrl-C
  or SIGTERM saves a checkpoint and returns.

Nothing here is imported by the SB3 path; Ray is imported when a function runs.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evac2d.atomic import atomic_output
from evac2d.config import ConfigError
from evac2d.errors import first_line
from evac2d.eval.policies import RLLIB_MODULE_ID, latest_rllib_checkpoint
from evac2d.training.card import final_evaluation, json_safe, library_versions, recipe_source_state
from evac2d.training.recipe import TrainingRecipe
from evac2d.training.rllib_settings import MODEL_KEYS
from evac2d.training.runs import (
    RunPaths,
    check_fresh_run,
    check_resumable,
    remove_failed_run,
    start_fresh_run,
    terminate_as_interrupt,
    write_manifest,
)

SHARED_POLICY = RLLIB_MODULE_ID
"""The module id every robot's agent id maps to."""
RLLIB_MANIFEST_KEYS = ("backend", "algorithm", "mode")
"""Recipe keys a resumed RLlib run must keep (``run.json``)."""
OBJECT_STORE_BYTES = 256 * 1024**2
"""Object store of a local Ray that :func:`ray_session` starts."""
PROGRESS_COLUMNS = ("time/total_timesteps", "rollout/ep_rew_mean", "rollout/ep_len_mean", "time/iterations",
                    "time/time_elapsed")
"""Columns of an RLlib run's ``progress.csv`` (named as in SB3's log, so ``evac2d plot curves`` reads both)."""
TRAINING_KEYS = {"lr": "lr", "gamma": "gamma", "lambda_": "lambda_", "train_batch_size": "train_batch_size_per_learner",
                 "minibatch_size": "minibatch_size", "num_epochs": "num_epochs", "entropy_coeff": "entropy_coeff",
                 "clip_param": "clip_param", "vf_clip_param": "vf_clip_param", "vf_loss_coeff": "vf_loss_coeff",
                 "grad_clip": "grad_clip", "kl_coeff": "kl_coeff"}
"""Recipe hyperparameter -> keyword of ``PPOConfig.training``."""


def policy_mapping(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """RLlib's policy mapping: every robot to :data:`SHARED_POLICY` (one network for all)."""
    return SHARED_POLICY


@dataclass(frozen=True)
class RLlibTrainingResult:
    """What :func:`train_rllib` produced.

    Attributes:
        paths: The run's paths.
        policy: The final policy folder (``NAME.rllib``); None when interrupted.
        steps: Robot turns trained in all (resumed ones included).
        interrupted: Ctrl-C or SIGTERM stopped the run (a checkpoint was saved, no card).
        card: The card (None when interrupted).
        checkpoint: The last Algorithm checkpoint.
        module_ids: The RLModule ids of the trained Algorithm (``[SHARED_POLICY]``).
    """

    paths: RunPaths
    policy: Path | None
    steps: int
    interrupted: bool
    card: dict[str, Any] | None
    checkpoint: Path | None
    module_ids: tuple[str, ...]


def policy_folder(paths: RunPaths) -> Path:
    """The final policy of an RLlib run: ``NAME.rllib`` next to the recipe."""
    return paths.policy.with_suffix(".rllib")


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[dict[str, Any]]:
    """Ray for the duration of the block: the running session, the cluster at ``address``, or a local one.

    Args:
        address: A cluster to join (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``); None:
            ``RAY_ADDRESS`` if set, else a local Ray started here.
        num_cpus: CPUs of a local Ray (default: this machine's).

    Yields:
        ``{"address": what was joined or "local", "started": bool, "cpus": cluster CPUs}``.

    The SIGINT and SIGTERM handlers are as before once the block ends (``ray.init``
    replaces them and ``ray.shutdown`` leaves its own in place).
    """
    import ray

    if ray.is_initialized():
        yield {"address": "running session", "started": False, "cpus": ray.cluster_resources().get("CPU")}
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    handlers = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    if address:
        ray.init(address=address, log_to_driver=False)
        where = address
    else:
        ray.init(num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False,
                 object_store_memory=OBJECT_STORE_BYTES, _temp_dir=tempfile.mkdtemp(prefix="evac2d-ray-"),
                 log_to_driver=False)
        where = "local"
    try:
        yield {"address": where, "started": True, "cpus": ray.cluster_resources().get("CPU")}
    finally:
        ray.shutdown()
        if threading.current_thread() is threading.main_thread():
            for signum, handler in handlers.items():  # ray.init installs its own and leaves them behind
                signal.signal(signum, handler)


def build_config(recipe: TrainingRecipe) -> Any:
    """The ``PPOConfig`` of an RLlib recipe (new API stack, one shared module).

    Raises:
        ConfigError: RLlib refused a value (one line naming the file).
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from evac2d.envs.rllib import register

    assert recipe.rllib is not None  # backend "rllib" fills it in
    hyper = dict(recipe.hyperparameters)
    model = {key: (list(hyper[key]) if key == "fcnet_hiddens" else hyper[key]) for key in MODEL_KEYS if key in hyper}
    training = {TRAINING_KEYS[key]: value for key, value in hyper.items() if key in TRAINING_KEYS}
    settings = recipe.rllib
    try:
        return (PPOConfig()
                .environment(register(), env_config={"scenario": recipe.scenario.to_dict(), "mode": recipe.mode})
                .env_runners(num_env_runners=settings.env_runners, num_envs_per_env_runner=settings.num_envs_per_runner,
                             rollout_fragment_length=settings.rollout_fragment_length)
                .multi_agent(policies={SHARED_POLICY}, policy_mapping_fn=policy_mapping, count_steps_by="agent_steps")
                .training(**training)
                .rl_module(model_config=DefaultModelConfig(**model))
                .learners(num_learners=0)
                .debugging(seed=recipe.seed, log_level="ERROR"))
    except (ValueError, TypeError) as error:
        raise ConfigError(f"{_where(recipe)}RLlib refused the recipe: {first_line(error)}") from None


def _where(recipe: TrainingRecipe) -> str:
    return f"{recipe.source}: " if recipe.source else ""


def agent_steps(result: Mapping[str, Any]) -> int:
    """Robot turns sampled over the run's life, from one ``Algorithm.train()`` result."""
    lifetime = result.get("env_runners", {}).get("num_agent_steps_sampled_lifetime", 0)
    if isinstance(lifetime, Mapping):
        return int(sum(float(v) for v in lifetime.values()))
    return int(lifetime)


def _mean_robot_return(result: Mapping[str, Any], n_robots: int) -> float | None:
    runners = result.get("env_runners", {})
    per_agent = runners.get("agent_episode_returns_mean")
    if isinstance(per_agent, Mapping) and per_agent:
        return float(sum(per_agent.values()) / len(per_agent))
    total = runners.get("episode_return_mean")
    return None if total is None else float(total) / n_robots


def save_checkpoint(algo: Any, folder: Path, name: str, steps: int) -> Path:
    """Save the Algorithm to ``folder/NAME_<steps>_steps`` (written aside, then renamed into place)."""
    target = folder / f"{name}_{steps}_steps"
    if target.exists():
        return target
    partial = folder / f".{target.name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    algo.save_to_path(str(partial.resolve()))
    partial.rename(target)
    return target


def save_policy(algo: Any, target: Path) -> Path:
    """Save the shared RLModule to ``target`` (replacing an earlier one only once the new one is written)."""
    partial = target.with_name(f".{target.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    algo.get_module(SHARED_POLICY).save_to_path(str(partial.resolve()))
    if target.exists():
        shutil.rmtree(target)
    partial.rename(target)
    return target


def train_rllib(recipe: TrainingRecipe, paths: RunPaths, resume: bool = False, overwrite: bool = False,
                address: str | None = None, progress: bool = True,
                on_iteration: Callable[[int, Mapping[str, Any]], None] | None = None) -> RLlibTrainingResult:
    """Train an RLlib recipe writing to ``paths`` (see the module docs).

    Args:
        recipe: A recipe with ``backend = "rllib"``.
        paths: Where the outputs go.
        resume: Continue from the latest checkpoint in ``paths.checkpoints``.
        overwrite: Move an earlier run aside and start afresh.
        address: A Ray cluster to join (see :func:`ray_session`).
        progress: Print one line per training iteration.
        on_iteration: Called with ``(steps, result)`` after every training iteration (tests).

    Raises:
        FileNotFoundError: ``resume`` without a checkpoint.
        RunExistsError: A fresh run would replace an earlier one.
        ConfigError: The recipe cannot run (one line naming the file and key).
        ValueError: Both ``resume`` and ``overwrite``.
    """
    if recipe.backend != "rllib":
        raise ValueError(f"train_rllib needs a recipe with backend = \"rllib\", not {recipe.backend!r}")
    try:
        import ray.rllib  # noqa: F401
    except ImportError as error:
        raise ConfigError(f"{_where(recipe)}backend = \"rllib\" needs Ray: pip install 'evac2d[ray]' "
                          f"({error})") from None
    if resume and overwrite:
        raise ValueError("resume and overwrite exclude each other: --resume continues the earlier run, "
                         "--overwrite moves it aside and starts again")
    policy_path = policy_folder(paths)
    source_tree = recipe_source_state(recipe, own_outputs=(policy_path, paths.card, paths.run))
    earlier = False if resume else check_fresh_run(paths, overwrite)
    resumed_from, checkpoint = 0, None
    if resume:
        _check_backend(paths, _where(recipe))  # first: an SB3 run has no RLlib checkpoint to report
        latest = latest_rllib_checkpoint(paths.checkpoints)
        if latest is None:
            raise FileNotFoundError(f"cannot resume: no RLlib checkpoint (NAME_<steps>_steps/) in {paths.checkpoints}")
        checkpoint, resumed_from = latest
        check_resumable({key: getattr(recipe, key) for key in ("algorithm", "policy", "mode")}, paths, checkpoint,
                        _where(recipe))
    if recipe.torch_threads:  # the driver's learner (and its env copies with env_runners = 0), as for SB3
        import torch

        torch.set_num_threads(recipe.torch_threads)
    config = build_config(recipe)
    env_runners = recipe.rllib.env_runners if recipe.rllib else 0
    with ray_session(address, num_cpus=max(os.cpu_count() or 1, env_runners)) as ray_info:
        algo = _build(config, recipe)
        try:
            if checkpoint is not None:
                algo.restore_from_path(str(checkpoint.resolve()))
            if not resume:
                moved = start_fresh_run(paths, earlier)
                if moved is not None:
                    print(f"moved the earlier run {paths.run} to {moved}")
            try:
                return _train(recipe, paths, algo, resumed_from, resume, progress, on_iteration, source_tree,
                              ray_info)
            except BaseException:
                if not resume:
                    remove_failed_run(paths)
                raise
        finally:
            algo.stop()


def _build(config: Any, recipe: TrainingRecipe) -> Any:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return config.build_algo()
    except ConfigError:
        raise
    except (ValueError, TypeError) as error:  # RLlib's own checks of the config
        raise ConfigError(f"{_where(recipe)}RLlib refused the recipe: {first_line(error)}") from None


def _check_backend(paths: RunPaths, where: str) -> None:
    if not paths.manifest.is_file():
        return
    recorded = json.loads(paths.manifest.read_text(encoding="utf-8")).get("backend", "sb3")
    if recorded != "rllib":
        raise ConfigError(f"{where}cannot resume {paths.run}: it was trained with backend = {recorded!r}, the recipe "
                          "now says 'rllib'; put the backend back, or start again with --overwrite")


def _train(recipe: TrainingRecipe, paths: RunPaths, algo: Any, resumed_from: int, resume: bool, progress: bool,
           on_iteration: Callable[[int, Mapping[str, Any]], None] | None, source_tree: dict[str, Any],
           ray_info: dict[str, Any]) -> RLlibTrainingResult:
    from evac2d.eval.policies import RLlibPolicy

    paths.checkpoints.mkdir(parents=True, exist_ok=True)
    if not paths.manifest.exists():
        write_manifest(paths, {**{key: getattr(recipe, key) for key in RLLIB_MANIFEST_KEYS},
                               "policy": recipe.policy, "module_id": SHARED_POLICY,
                               "recipe": str(recipe.source) if recipe.source else None})
    if resume and paths.progress_csv.exists():
        paths.progress_csv.rename(paths.run / f"progress.before_{resumed_from}.csv")
    steps, iteration = resumed_from, 0
    next_checkpoint = (steps // recipe.checkpoint_interval + 1) * recipe.checkpoint_interval
    checkpoint: Path | None = None
    start = time.perf_counter()
    interrupted = stopped_by_wall_time = False
    with open(paths.progress_csv, "w", newline="", encoding="utf-8") as log:
        writer = csv.writer(log)
        writer.writerow(PROGRESS_COLUMNS)
        try:
            with terminate_as_interrupt():
                while steps < recipe.total_steps:
                    result = algo.train()
                    iteration += 1
                    steps = max(agent_steps(result), steps)
                    elapsed = time.perf_counter() - start
                    mean_return = _mean_robot_return(result, recipe.scenario.n_robots)
                    episode_len = result.get("env_runners", {}).get("episode_len_mean")
                    writer.writerow([steps, "" if mean_return is None else mean_return,
                                     "" if episode_len is None else episode_len, iteration, round(elapsed, 2)])
                    log.flush()
                    if progress:
                        print(f"{recipe.name}: {steps}/{recipe.total_steps} robot turns, iteration {iteration}, "
                              f"mean return per robot {mean_return if mean_return is None else round(mean_return, 3)}"
                              f", {(steps - resumed_from) / max(elapsed, 1e-9):.0f} turns/s", flush=True)
                    if on_iteration is not None:
                        on_iteration(steps, result)
                    if steps >= next_checkpoint and steps < recipe.total_steps:
                        checkpoint = save_checkpoint(algo, paths.checkpoints, recipe.name, steps)
                        next_checkpoint = (steps // recipe.checkpoint_interval + 1) * recipe.checkpoint_interval
                    if recipe.max_wall_time_s and elapsed >= recipe.max_wall_time_s:
                        stopped_by_wall_time = True
                        break
        except KeyboardInterrupt:
            interrupted = True
    wall = time.perf_counter() - start
    checkpoint = save_checkpoint(algo, paths.checkpoints, recipe.name, steps)
    module_ids = tuple(sorted(algo.env_runner.module.keys())) if algo.env_runner is not None else (SHARED_POLICY,)
    if interrupted:
        print(f"interrupted at {steps} robot turns; checkpoint saved to {checkpoint}; continue with "
              f"evac2d train {recipe.source or 'RECIPE'} --resume")
        return RLlibTrainingResult(paths, None, steps, True, None, checkpoint, module_ids)
    policy_path = save_policy(algo, policy_folder(paths))
    evaluation = None
    if recipe.eval_episodes:
        try:
            evaluation = final_evaluation(RLlibPolicy.load(policy_path), recipe)
        except Exception as error:  # the policy is saved; a failing evaluation must not lose the run
            warnings.warn(f"final evaluation of {recipe.name} failed: {error!r}; the card records the error")
            evaluation = {"error": repr(error)}
    card = {
        "name": recipe.name,
        "backend": "rllib",
        "recipe": recipe.to_dict(),
        "versions": library_versions(),
        **source_tree,
        "steps": steps,
        "resumed_from_steps": resumed_from,
        "module_ids": list(module_ids),
        "ray": {key: ray_info[key] for key in ("address", "cpus")},
        "policy": str(policy_path),
        "checkpoint": str(checkpoint),
        "wall_time_s": round(wall, 2),
        "stopped_by_wall_time": stopped_by_wall_time,
        "steps_per_second": round((steps - resumed_from) / wall, 1) if wall > 0 else None,
        "evaluation": evaluation,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    with atomic_output(paths.card) as tmp:
        tmp.write_text(json.dumps(json_safe(card), indent=2, default=str, allow_nan=False) + "\n", encoding="utf-8")
    return RLlibTrainingResult(paths, policy_path, steps, False, card, checkpoint, module_ids)
