"""Training speed: SB3 timesteps per second of DQN and PPO on the baseline grid.

A timestep is one robot slot of one env copy stepping once (SB3's
``num_timesteps``), so 8 copies of the 3-robot baseline add 24 per VecEnv step.
The DQN figure includes gradient steps (its ``learning_starts`` is set low so
that most of the run trains); the PPO figure includes its update epochs.
"""

from __future__ import annotations

import time
from typing import Any

from evac2d.config import preset
from evac2d.training.recipe import TrainingRecipe
from evac2d.training.train import build_model
from evac2d.training.vec_env import make_vec_env

BENCH_HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "DQN": {"learning_rate": 1e-4, "batch_size": 4096, "buffer_size": 50_000, "learning_starts": 2_000,
            "train_freq": 4, "target_update_interval": 10_000, "exploration_fraction": 0.3,
            "exploration_final_eps": 0.1, "policy_kwargs": {"net_arch": [64, 64]}},
    "PPO": {"n_steps": 128, "batch_size": 768, "n_epochs": 4, "policy_kwargs": {"net_arch": [64, 64]}},
}
"""Hyperparameters of the benchmark runs (the paper's DQN; a small-rollout PPO)."""


def bench_algorithm(algorithm: str, steps: int = 20_000, n_envs: int = 8, mode: str = "grid",
                    seed: int = 0, torch_threads: int = 1) -> float:
    """Train ``algorithm`` for ``steps`` timesteps on the baseline and return timesteps per second."""
    import torch

    if torch_threads:
        torch.set_num_threads(torch_threads)
    recipe = TrainingRecipe(scenario=preset("baseline"), mode=mode, algorithm=algorithm,
                            hyperparameters=BENCH_HYPERPARAMETERS[algorithm], total_steps=steps, n_envs=n_envs,
                            seed=seed, eval_episodes=0)
    env = make_vec_env(recipe.scenario, mode, n_envs, seed)
    model = build_model(recipe, env)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - start
    env.close()
    return model.num_timesteps / seconds


def bench_training(steps: int | None = None, quick: bool = False, mode: str = "grid") -> dict[str, float]:
    """Training timesteps per second of DQN and PPO on the baseline, printed and returned.

    Args:
        steps: Timesteps per algorithm (default 20000; 5000 when ``quick``).
        quick: A shorter run, for a fast look.
        mode: ``"grid"`` or ``"physics"``.

    Returns:
        ``{"dqn_steps_per_s": ..., "ppo_steps_per_s": ...}``.
    """
    if steps is None:
        steps = 5_000 if quick else 20_000
    results: dict[str, float] = {}
    for algorithm in ("DQN", "PPO"):
        rate = bench_algorithm(algorithm, steps=steps, mode=mode)
        results[f"{algorithm.lower()}_steps_per_s"] = rate
        print(f"training {algorithm:<4} {rate:>10.0f} steps/s ({mode}, baseline, 8 copies x 3 robots, "
              f"{steps} steps)")
    return results
