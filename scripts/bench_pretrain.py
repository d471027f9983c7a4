"""Print the seconds of a recipe's behaviour cloning with 1 and with N workers: playing the shepherd, then one fit.

Usage: python scripts/bench_pretrain.py [--recipe policies/evacuate_grid.toml] [--episodes 64] [--workers 2]

Both halves run in this one process, one after the other, so read the ratios, not the seconds. The
demonstrations of both runs are compared row by row (they must be the same).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from evac2d.training.imitation import collect_demonstrations, fit_policy
from evac2d.training.recipe import load_recipe
from evac2d.training.train import build_env, build_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="policies/evacuate_grid.toml", help="a recipe with a [pretrain] table")
    parser.add_argument("--episodes", type=int, default=64, help="demonstration episodes (default 64)")
    parser.add_argument("--workers", type=int, default=2, help="workers to compare with 1 (default 2)")
    args = parser.parse_args()
    recipe = load_recipe(args.recipe)
    if recipe.pretrain is None:
        parser.error(f"argument --recipe: {args.recipe} has no [pretrain] table")
    config = recipe.pretrain
    scenarios = recipe.training_scenarios
    seconds, data = {}, {}
    for workers in (1, args.workers):
        tic = time.perf_counter()
        data[workers] = collect_demonstrations("shepherd", scenarios, recipe.mode, args.episodes, 9_000_000, 0.99,
                                               workers=workers)
        seconds[workers] = time.perf_counter() - tic
    same = all(np.array_equal(getattr(data[1], k), getattr(data[args.workers], k))
               for k in ("observations", "actions", "returns"))
    print(f"playing {args.episodes} shepherd episodes ({len(data[1])} pairs, {recipe.mode}): "
          f"1 worker {seconds[1]:.1f} s, {args.workers} workers {seconds[args.workers]:.1f} s, "
          f"ratio {seconds[1] / seconds[args.workers]:.2f}; same demonstrations: {same}")
    env = build_env(recipe)
    fits = {}
    for threads in (1, args.workers):
        torch.manual_seed(0)
        model = build_model(recipe, env)
        torch.set_num_threads(threads)
        tic = time.perf_counter()
        fit_policy(model.policy, data[1], 1, config.batch_size, config.learning_rate, config.value_coef,
                   np.random.default_rng(0))
        fits[threads] = time.perf_counter() - tic
    env.close()
    print(f"one epoch over {len(data[1])} pairs: 1 torch thread {fits[1]:.1f} s, {args.workers} threads "
          f"{fits[args.workers]:.1f} s, ratio {fits[1] / fits[args.workers]:.2f}")


if __name__ == "__main__":
    main()
